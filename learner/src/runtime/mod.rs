//! A training run: one actor task per env worker (`actor`, choosing actions with `action`
//! and exploring with `noise`, assembling episodes in `collector`, the set of them in
//! `fleet`, local worker processes in `local_worker`), the update thread (`learner`) with its schedule, in-run evaluation rounds
//! (`eval_rounds`), checkpoints and the replay they cover on disk (`replay_store`), metrics
//! and progress; `train` wires them together.

pub mod action;
pub mod actor;
pub mod checkpoint;
pub mod collector;
pub mod coordination;
pub mod env_shape;
pub mod eval_rounds;
pub mod fleet;
pub mod learner;
pub mod local_worker;
pub mod metrics;
pub mod noise;
pub mod progress;
pub mod replay_store;
pub mod run_dir;
pub mod schedule;
pub mod train;
