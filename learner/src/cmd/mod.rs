//! The `vacm` subcommands, one module each with its own clap arguments.

pub mod bench;
pub mod eval;
pub mod reproduce;
pub mod saliency;
