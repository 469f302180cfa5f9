//! The gRPC client of the env workers: `codec` decodes the proto's tensors, `batch` a
//! reset's or step's results, `spec` a worker's Spec, `security` holds the token and TLS settings (the token sent by
//! an interceptor), `session` the Session stream and the one-off calls.

pub mod batch;
pub mod codec;
pub mod security;
pub mod session;
pub mod spec;

pub use batch::Batch;
pub use session::{health_of, spec_of, EnvClient};
pub use spec::WorkerSpec;
