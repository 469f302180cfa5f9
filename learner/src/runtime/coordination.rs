//! What the actors and the update thread share, and the rules between them, in one place.
//!
//! - **Counters**: env steps (the actors count them), updates (the learner counts them).
//! - **The update-to-data rule**: the learner owes `sac.updates_per_step` updates per env step
//!   past the warm-up (`UpdateBudget`); the actors hold back while the learner is more than
//!   `run.max_lead_steps` env steps' worth of updates behind, unless it has nothing to
//!   update on yet (a resumed run refilling its replay) or the run is stopping.
//! - **Evaluation rounds**: the learner opens round N (and freezes the weights it plays);
//!   each actor plays every round it has not played; the learner closes a round when every
//!   expected worker has reported, and an actor that joins later starts after the last closed
//!   one.
//! - **Weights**: the acting copy (refreshed by the learner every `run.weight_sync_every`
//!   updates) and the evaluation round's frozen copy.
//! - **Stopping**: one flag, set by Ctrl-C, the learner's end or a fatal error.
//!
//! Every access is sequentially consistent: these are a handful of operations per env step
//! or update, where clarity costs nothing measurable.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::SeqCst};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use crate::algo::networks::Networks;
use crate::config::Config;
use crate::runtime::schedule::UpdateBudget;

pub struct Coordination {
    budget: UpdateBudget,
    /// `run.max_lead_steps` in updates.
    max_lead_updates: f64,
    env_steps: AtomicU64,
    updates: AtomicU64,
    stop: AtomicBool,
    /// Nanoseconds the actors waited for the learner, and acted in all.
    env_wait_ns: AtomicU64,
    actor_ns: AtomicU64,
    learner_ready: AtomicBool,
    evaluations_opened: AtomicU64,
    evaluations_closed: AtomicU64,
    active_workers: AtomicU64,
    /// Training resets per worker slot (checkpointed); grows as workers join.
    resets: Mutex<Vec<Arc<AtomicU64>>>,
    acting_copy: Mutex<Networks>,
    evaluation_copy: Mutex<Networks>,
}

impl Coordination {
    /// At `env_steps` and `updates` (a resumed run's) with `replay_transitions` in the
    /// replay, with the resumed reset counts per slot, and both copies of the weights given.
    pub fn new(
        config: &Config,
        (env_steps, updates, replay_transitions): (u64, u64, usize),
        resets: &[u64],
        acting_copy: Networks,
        evaluation_copy: Networks,
    ) -> Self {
        Self {
            budget: UpdateBudget::new(&config.sac, env_steps, updates, replay_transitions),
            max_lead_updates: config.run.max_lead_steps as f64 * config.sac.updates_per_step,
            env_steps: AtomicU64::new(env_steps),
            updates: AtomicU64::new(updates),
            stop: AtomicBool::new(false),
            env_wait_ns: AtomicU64::new(0),
            actor_ns: AtomicU64::new(0),
            learner_ready: AtomicBool::new(false),
            evaluations_opened: AtomicU64::new(0),
            evaluations_closed: AtomicU64::new(0),
            active_workers: AtomicU64::new(0),
            resets: Mutex::new(
                resets
                    .iter()
                    .map(|&r| Arc::new(AtomicU64::new(r)))
                    .collect(),
            ),
            acting_copy: Mutex::new(acting_copy),
            evaluation_copy: Mutex::new(evaluation_copy),
        }
    }

    // Stopping.

    pub fn request_stop(&self) {
        self.stop.store(true, SeqCst);
    }

    pub fn stopping(&self) -> bool {
        self.stop.load(SeqCst)
    }

    // Counters.

    pub fn env_steps(&self) -> u64 {
        self.env_steps.load(SeqCst)
    }

    /// The actors played `count` more env steps.
    pub fn count_env_steps(&self, count: u64) {
        self.env_steps.fetch_add(count, SeqCst);
    }

    pub fn updates(&self) -> u64 {
        self.updates.load(SeqCst)
    }

    /// The learner has made `updates` updates in all.
    pub fn set_updates(&self, updates: u64) {
        self.updates.store(updates, SeqCst);
    }

    // The update-to-data rule.

    /// Whether the learner, having made `updates_done`, owes another update at `env_steps`;
    /// `ready` says whether its replay can serve one (the actors read it).
    pub fn update_owed(&self, env_steps: u64, updates_done: u64, ready: bool) -> bool {
        self.learner_ready.store(ready, SeqCst);
        ready && (updates_done as f64) < self.budget.owed(env_steps)
    }

    /// Whether the actors must hold back now: the learner is more than the allowed lead
    /// behind, past the warm-up, and can update.
    pub fn actors_must_wait(&self) -> bool {
        let env_steps = self.env_steps();
        if self.budget.warming_up(env_steps) || self.stopping() || !self.learner_ready.load(SeqCst)
        {
            return false;
        }
        self.budget.owed(env_steps) - self.updates() as f64 > self.max_lead_updates
    }

    // Time accounting.

    pub fn add_acting_time(&self, acted: Duration) {
        self.actor_ns.fetch_add(acted.as_nanos() as u64, SeqCst);
    }

    pub fn add_env_wait(&self, waited: Duration) {
        self.env_wait_ns.fetch_add(waited.as_nanos() as u64, SeqCst);
    }

    /// The share of the actors' time spent waiting for the learner.
    pub fn env_wait_share(&self) -> f64 {
        self.env_wait_ns.load(SeqCst) as f64 / self.actor_ns.load(SeqCst).max(1) as f64
    }

    // Evaluation rounds.

    /// Freezes `nets` as the weights of a new round; returns its number (1, 2, ...).
    pub fn open_evaluation(&self, nets: &Networks) -> crate::error::Result<u64> {
        self.evaluation_copy().copy_from(nets)?;
        Ok(self.evaluations_opened.fetch_add(1, SeqCst) + 1)
    }

    /// The last round opened (0: none yet).
    pub fn evaluations_opened(&self) -> u64 {
        self.evaluations_opened.load(SeqCst)
    }

    pub fn close_evaluation(&self, round: u64) {
        self.evaluations_closed.fetch_max(round, SeqCst);
    }

    /// The last round closed: an actor that joins now starts after it.
    pub fn evaluations_closed(&self) -> u64 {
        self.evaluations_closed.load(SeqCst)
    }

    // Workers.

    pub fn set_active_workers(&self, count: usize) {
        self.active_workers.store(count as u64, SeqCst);
    }

    /// Actors running now (at least 1: the evaluation episodes are shared among them).
    pub fn active_workers(&self) -> usize {
        self.active_workers.load(SeqCst).max(1) as usize
    }

    /// The reset counter of worker slot `slot`, created at 0 for a new slot.
    pub fn reset_counter(&self, slot: usize) -> Arc<AtomicU64> {
        let mut resets = self.resets.lock().expect("resets lock");
        if resets.len() <= slot {
            resets.resize_with(slot + 1, || Arc::new(AtomicU64::new(0)));
        }
        resets[slot].clone()
    }

    /// Every slot's reset count (for the checkpoint).
    pub fn reset_counts(&self) -> Vec<u64> {
        let resets = self.resets.lock().expect("resets lock");
        resets.iter().map(|r| r.load(SeqCst)).collect()
    }

    // Weights.

    /// The weights the actors explore with.
    pub fn acting_copy(&self) -> MutexGuard<'_, Networks> {
        self.acting_copy.lock().expect("acting copy lock")
    }

    /// The weights of the current evaluation round.
    pub fn evaluation_copy(&self) -> MutexGuard<'_, Networks> {
        self.evaluation_copy.lock().expect("evaluation copy lock")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::networks::VALVE;

    fn coordination(config: &Config) -> Coordination {
        let nets = || Networks::new(config, &VALVE, tch::Device::Cpu);
        Coordination::new(config, (0, 0, 0), &[3], nets(), nets())
    }

    #[test]
    fn actors_wait_only_when_the_learner_can_update_and_lags_too_far() {
        let mut config = Config::default();
        config.model.kind = crate::config::ModelKind::Sac;
        config.sac.warmup_steps = 100;
        config.sac.updates_per_step = 1.0;
        config.run.max_lead_steps = 10;
        let c = coordination(&config);
        c.count_env_steps(200); // 100 updates owed past the warm-up
        assert!(!c.actors_must_wait(), "the learner cannot update yet");
        assert!(c.update_owed(c.env_steps(), 0, true));
        assert!(c.actors_must_wait());
        c.set_updates(95);
        assert!(!c.actors_must_wait(), "5 behind is within the lead");
        c.set_updates(0);
        c.request_stop();
        assert!(!c.actors_must_wait(), "a stopping run never holds actors");
    }

    #[test]
    fn rounds_and_reset_counters() {
        let config = Config::default();
        let c = coordination(&config);
        let nets = Networks::new(&config, &VALVE, tch::Device::Cpu);
        assert_eq!(c.open_evaluation(&nets).unwrap(), 1);
        assert_eq!(c.open_evaluation(&nets).unwrap(), 2);
        c.close_evaluation(2);
        c.close_evaluation(1); // late: never moves back
        assert_eq!(c.evaluations_closed(), 2);
        c.reset_counter(2).fetch_add(5, SeqCst);
        assert_eq!(c.reset_counts(), [3, 0, 5]);
    }
}
