//! The `vacm` subcommands, one module each with its own clap arguments.

pub mod bench;
pub mod config;
pub mod diagnose;
pub mod eval;
pub mod report;
pub mod reproduce;
pub mod saliency;
pub mod train;
