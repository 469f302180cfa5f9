//! A run's clock: how many updates it owes, and when it evaluates, checkpoints, reports and
//! stops. Pure bookkeeping, apart from the work it schedules, so each rule has a test.

use std::time::{Duration, Instant};

use crate::config::{RunConfig, SacConfig};

/// How often the learner logs a status line.
pub const STATUS_EVERY: Duration = Duration::from_secs(30);

/// The updates a run owes as its env steps grow: `updates_per_step` per env step past a
/// warm-up of `warmup_steps`. The learner updates while it owes; the actors wait while they
/// are too far ahead of it.
///
/// A fresh run warms up from step 0. A resumed run whose stored replay came back with at
/// least a warm-up's transitions (`run.persist_replay`) continues the budget of the run that
/// stopped: it owes what that run owed at its checkpoint, including the updates it was
/// behind by then (the learner trails the actors by up to `run.max_lead_steps`), so the two
/// make the same number of updates by the same env step. A stored replay with fewer
/// transitions (a checkpoint inside the first warm-up, or segments dropped as damaged)
/// warms up for what it lacks. Without a stored replay (turned off, or a run from before it
/// was stored) the run starts empty and warms up again from where it stands (on its
/// policy's actions, not random ones), owing nothing for its earlier steps: otherwise it
/// would owe its whole debt at once and draw it from its first few episodes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpdateBudget {
    /// The env step at which the warm-up ends and updates are owed again.
    warm_until: u64,
    /// Updates owed at `warm_until`.
    owed_at_warm_until: f64,
    updates_per_step: f64,
}

impl UpdateBudget {
    /// The budget of a run standing at `env_steps` and `updates` (0 and 0, or a resumed
    /// run's counters) with `replay_transitions` in its replay.
    pub fn new(sac: &SacConfig, env_steps: u64, updates: u64, replay_transitions: usize) -> Self {
        let lacking = sac.warmup_steps.saturating_sub(replay_transitions as u64);
        // What the stopped run was behind by at its checkpoint; it counts only when the
        // replay came back whole enough to skip the warm-up.
        let behind = if lacking == 0 {
            let owed = env_steps.saturating_sub(sac.warmup_steps) as f64 * sac.updates_per_step;
            (owed - updates as f64).max(0.0)
        } else {
            0.0
        };
        Self {
            warm_until: env_steps + lacking,
            owed_at_warm_until: updates as f64 + behind,
            updates_per_step: sac.updates_per_step,
        }
    }

    /// Updates owed after `env_steps`.
    pub fn owed(&self, env_steps: u64) -> f64 {
        let past_warm_up = env_steps.saturating_sub(self.warm_until);
        self.owed_at_warm_until + past_warm_up as f64 * self.updates_per_step
    }

    /// Whether the replay is still filling before updates (re)start.
    pub fn warming_up(&self, env_steps: u64) -> bool {
        env_steps < self.warm_until
    }
}

/// Why a run ends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StopReason {
    /// `run.steps` env steps done.
    Steps,
    /// `run.wall_time_limit_s` reached.
    WallTime,
    /// Ctrl-C, or the caller's shutdown signal.
    Interrupted,
}

/// The first multiple of `every` past `env_steps` (never, for 0): a resumed run keeps the
/// grid of the run that stopped, so their evaluations line up.
fn next_multiple_after(env_steps: u64, every: u64) -> u64 {
    env_steps
        .checked_div(every)
        .map_or(u64::MAX, |periods| (periods + 1).saturating_mul(every))
}

/// When a run evaluates, checkpoints, reports and stops.
#[derive(Clone, Debug)]
pub struct RunSchedule {
    steps: u64,
    wall_time_limit: Option<Duration>,
    eval_every: u64,
    checkpoint_every: u64,
    next_eval: u64,
    next_checkpoint: u64,
    next_status: Instant,
}

impl RunSchedule {
    /// The schedule of a run standing at `env_steps` (0, or where a resumed run left off).
    pub fn new(run: &RunConfig, env_steps: u64, now: Instant) -> Self {
        Self {
            steps: run.steps,
            wall_time_limit: run.wall_time_limit(),
            eval_every: run.eval_every,
            checkpoint_every: run.checkpoint_every,
            next_eval: next_multiple_after(env_steps, run.eval_every),
            next_checkpoint: next_multiple_after(env_steps, run.checkpoint_every),
            next_status: now + STATUS_EVERY,
        }
    }

    /// Whether the run should end now, and why (an interruption first).
    pub fn stop_reason(
        &self,
        env_steps: u64,
        elapsed: Duration,
        interrupted: bool,
    ) -> Option<StopReason> {
        if interrupted {
            Some(StopReason::Interrupted)
        } else if env_steps >= self.steps {
            Some(StopReason::Steps)
        } else if self.wall_time_limit.is_some_and(|limit| elapsed >= limit) {
            Some(StopReason::WallTime)
        } else {
            None
        }
    }

    /// True once for every `eval_every` env steps reached (never for 0). Ask only when no
    /// round is in progress: a round that comes due meanwhile starts after it.
    pub fn evaluation_due(&mut self, env_steps: u64) -> bool {
        let due = env_steps >= self.next_eval;
        if due {
            self.next_eval += self.eval_every;
        }
        due
    }

    /// True once for every `checkpoint_every` env steps reached.
    pub fn checkpoint_due(&mut self, env_steps: u64) -> bool {
        let due = env_steps >= self.next_checkpoint;
        if due {
            self.next_checkpoint += self.checkpoint_every;
        }
        due
    }

    /// True every `STATUS_EVERY`.
    pub fn status_due(&mut self, now: Instant) -> bool {
        let due = now >= self.next_status;
        if due {
            self.next_status = now + STATUS_EVERY;
        }
        due
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run() -> RunConfig {
        RunConfig {
            steps: 1000,
            eval_every: 300,
            checkpoint_every: 400,
            ..RunConfig::default()
        }
    }

    #[test]
    fn updates_are_owed_past_the_warm_up_at_the_configured_ratio() {
        let sac = SacConfig {
            warmup_steps: 100,
            updates_per_step: 0.5,
            ..SacConfig::default()
        };
        let fresh = UpdateBudget::new(&sac, 0, 0, 0);
        assert_eq!(fresh.owed(50), 0.0);
        assert_eq!(fresh.owed(100), 0.0);
        assert_eq!(fresh.owed(300), 100.0);
        assert!(fresh.warming_up(99) && !fresh.warming_up(100));
    }

    #[test]
    fn a_resumed_run_with_its_replay_continues_the_budget_of_the_run_that_stopped() {
        let sac = SacConfig {
            warmup_steps: 100,
            updates_per_step: 0.5,
            ..SacConfig::default()
        };
        let uninterrupted = UpdateBudget::new(&sac, 0, 0, 0);
        // Saved at 5000 env steps after 2300 updates, 150 behind what it owed (2450).
        let resumed = UpdateBudget::new(&sac, 5000, 2300, 4000);
        assert!(!resumed.warming_up(5000));
        for env_steps in [5000, 5001, 6000, 70_000] {
            assert_eq!(resumed.owed(env_steps), uninterrupted.owed(env_steps));
        }
        // Ahead of the budget (a run resumed with fewer updates per step) it owes no debt.
        let ahead = UpdateBudget::new(&sac, 5000, 3000, 4000);
        assert_eq!(ahead.owed(5000), 3000.0);
        assert_eq!(ahead.owed(5200), 3100.0);
        // A checkpoint inside the first warm-up, replay and all: the same warm-up's end.
        let early = UpdateBudget::new(&sac, 60, 0, 60);
        assert!(early.warming_up(99) && !early.warming_up(100));
        assert_eq!(early.owed(300), uninterrupted.owed(300));
    }

    #[test]
    fn a_resumed_run_without_its_replay_warms_up_again_and_owes_no_debt() {
        let sac = SacConfig {
            warmup_steps: 100,
            updates_per_step: 1.0,
            ..SacConfig::default()
        };
        // Saved at 5000 env steps after 4800 updates: nothing more is owed until the empty
        // replay holds a warm-up's transitions, then one update per env step.
        let resumed = UpdateBudget::new(&sac, 5000, 4800, 0);
        assert_eq!(resumed.owed(5000), 4800.0);
        assert_eq!(resumed.owed(5099), 4800.0);
        assert!(resumed.warming_up(5099) && !resumed.warming_up(5100));
        assert_eq!(resumed.owed(5100), 4800.0);
        assert_eq!(resumed.owed(5300), 5000.0);
        // A replay of 40 transitions (the rest dropped as damaged) leaves 60 to warm up.
        let short = UpdateBudget::new(&sac, 5000, 4800, 40);
        assert!(short.warming_up(5059) && !short.warming_up(5060));
        assert_eq!(short.owed(5160), 4900.0);
    }

    #[test]
    fn evaluations_and_checkpoints_come_once_per_period() {
        let mut schedule = RunSchedule::new(&run(), 0, Instant::now());
        let evaluations: Vec<u64> = (0..=1000)
            .step_by(50)
            .filter(|&s| schedule.evaluation_due(s))
            .collect();
        assert_eq!(evaluations, [300, 600, 900]);
        let checkpoints: Vec<u64> = (0..=1000)
            .step_by(50)
            .filter(|&s| schedule.checkpoint_due(s))
            .collect();
        assert_eq!(checkpoints, [400, 800]);
        // A resumed run keeps the grid of the run that stopped; eval_every = 0 never
        // evaluates.
        let mut resumed = RunSchedule::new(&run(), 700, Instant::now());
        assert!(!resumed.evaluation_due(899) && resumed.evaluation_due(900));
        assert!(!resumed.checkpoint_due(799) && resumed.checkpoint_due(800));
        let mut on_the_grid = RunSchedule::new(&run(), 600, Instant::now());
        assert!(!on_the_grid.evaluation_due(600) && on_the_grid.evaluation_due(900));
        let mut never = RunSchedule::new(
            &RunConfig {
                eval_every: 0,
                ..run()
            },
            0,
            Instant::now(),
        );
        assert!(!never.evaluation_due(u64::MAX - 1));
    }

    #[test]
    fn a_run_stops_at_its_steps_its_wall_time_or_an_interruption() {
        let second = Duration::from_secs(1);
        let unlimited = RunSchedule::new(&run(), 0, Instant::now());
        assert_eq!(unlimited.stop_reason(999, 1000 * second, false), None);
        assert_eq!(
            unlimited.stop_reason(1000, second, false),
            Some(StopReason::Steps)
        );
        assert_eq!(
            unlimited.stop_reason(10, second, true),
            Some(StopReason::Interrupted)
        );
        let limited = RunSchedule::new(
            &RunConfig {
                wall_time_limit_s: 60.0,
                ..run()
            },
            0,
            Instant::now(),
        );
        assert_eq!(limited.stop_reason(10, 59 * second, false), None);
        assert_eq!(
            limited.stop_reason(10, 60 * second, false),
            Some(StopReason::WallTime)
        );
    }

    #[test]
    fn status_lines_come_every_period() {
        let start = Instant::now();
        let mut schedule = RunSchedule::new(&run(), 0, start);
        assert!(!schedule.status_due(start + STATUS_EVERY / 2));
        assert!(schedule.status_due(start + STATUS_EVERY));
        assert!(!schedule.status_due(start + STATUS_EVERY + STATUS_EVERY / 2));
        assert!(schedule.status_due(start + 2 * STATUS_EVERY + STATUS_EVERY / 2));
    }
}
