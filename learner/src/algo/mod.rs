//! The algorithm, on tensors: the paper's networks (`model/`, assembled in `networks`),
//! SAC's update (`sac`) and its optimiser (`adam`), the replay and its sampling (`replay`, `augment`), and the update's
//! FLOP count (`flops`). Nothing here knows of env workers, files or threads.

pub mod adam;
pub mod augment;
pub mod flops;
pub mod model;
pub mod networks;
pub mod replay;
pub mod sac;
