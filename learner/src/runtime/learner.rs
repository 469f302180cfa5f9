//! The update thread: owns the replay (and its store on disk) and the learner's networks,
//! takes the actors' episodes and evaluation results, updates while it owes updates, and
//! keeps the run's files (metrics, checkpoints, `best/`, `summary.json`) on the run's
//! schedule.

use std::collections::BTreeSet;
use std::sync::Arc;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, RecvTimeoutError};
use tracing::{info, warn};

use crate::algo::augment::sample_shifted;
use crate::algo::replay::Replay;
use crate::algo::sac::{Sac, UpdateStats};
use crate::config::Config;
use crate::error::Result;
use crate::runtime::action;
use crate::runtime::actor::ActorMessage;
use crate::runtime::checkpoint;
use crate::runtime::collector::FinishedEpisode;
use crate::runtime::coordination::Coordination;
use crate::runtime::eval_rounds::{EvaluationResult, EvaluationRound};
use crate::runtime::metrics::{
    CheckpointRecord, EpisodeRecord, EvalRecord, Metrics, ReplayRecord, ResetRecord, WorkerRecord,
};
use crate::runtime::progress::Reporter;
use crate::runtime::replay_store::{ReplayStore, Restored};
use crate::runtime::run_dir::RunDir;
use crate::runtime::schedule::{RunSchedule, StopReason};
use crate::CODE_VERSION;

/// Updates between `train` metric records.
const LOG_EVERY_UPDATES: u64 = 100;
/// How long the final evaluation may take before the run stops without it.
const FINAL_EVAL_TIMEOUT: Duration = Duration::from_secs(300);
/// How long the learner waits for a message when it owes no update.
const IDLE_WAIT: Duration = Duration::from_millis(20);

/// What a finished run reports (`summary.json`).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Summary {
    pub env_steps: u64,
    pub updates: u64,
    pub episodes: u64,
    pub wall_s: f64,
    /// Mean success of the last 20 training episodes the policy played.
    pub train_success: f64,
    /// Deterministic evaluation at the end (the last weights).
    pub eval_success: Option<f64>,
    /// The best deterministic evaluation of the run, whose weights `best/` holds.
    pub best_eval: Option<checkpoint::BestEvaluation>,
    /// The stored replay's segment files, bytes (none without `run.persist_replay`).
    pub replay_disk_bytes: Option<u64>,
    /// Raw bytes of the episodes this invocation stored, over their bytes on disk.
    pub replay_compression: Option<f64>,
}

/// Everything the update thread starts from.
pub struct LearnerParts {
    pub config: Config,
    pub coordination: Arc<Coordination>,
    pub messages: Receiver<ActorMessage>,
    pub sac: Sac,
    pub state: checkpoint::State,
    /// Empty, or the stored replay a resumed checkpoint covered (`restored` says what came).
    pub replay: Replay,
    pub store: Option<ReplayStore>,
    pub restored: Option<Restored>,
    pub run: RunDir,
    pub progress: bool,
    /// Whether the env reports success: the progress line's score is a success, else an
    /// episode return.
    pub reports_success: bool,
}

pub struct Learner {
    config: Config,
    coordination: Arc<Coordination>,
    messages: Receiver<ActorMessage>,
    sac: Sac,
    state: checkpoint::State,
    replay: Replay,
    store: Option<ReplayStore>,
    metrics: Metrics,
    reporter: Reporter,
    schedule: RunSchedule,
    run: RunDir,
    /// Worker slots with an open Session.
    connected: BTreeSet<usize>,
    evaluation: Option<EvaluationRound>,
    last_eval: Option<f64>,
    last_stats: UpdateStats,
}

impl Learner {
    pub fn new(parts: LearnerParts) -> Result<Self> {
        let LearnerParts {
            config,
            coordination,
            messages,
            sac,
            state,
            replay,
            store,
            restored,
            run,
            progress,
            reports_success,
        } = parts;
        let env_steps = state.counters.env_steps;
        let mut metrics = Metrics::open(&run)?;
        if let Some(restored) = restored {
            metrics.write(&ReplayRecord {
                env_steps,
                episodes: restored.episodes,
                transitions: restored.transitions,
                dropped: restored.dropped,
                seconds: restored.seconds,
            })?;
        }
        Ok(Self {
            metrics,
            reporter: Reporter::new(
                progress,
                config.run.steps,
                env_steps,
                sac.updates,
                reports_success,
            )
            .with_wall_time_limit(config.run.wall_time_limit()),
            schedule: RunSchedule::new(&config.run, env_steps, Instant::now()),
            connected: BTreeSet::new(),
            config,
            coordination,
            messages,
            sac,
            state,
            replay,
            store,
            run,
            evaluation: None,
            last_eval: None,
            last_stats: UpdateStats::default(),
        })
    }

    fn env_steps(&self) -> u64 {
        self.coordination.env_steps()
    }

    /// Runs until the schedule stops the run (with a final evaluation unless interrupted),
    /// then checkpoints and writes `summary.json`.
    pub fn run(mut self) -> Result<Summary> {
        let mut finishing: Option<Instant> = None;
        loop {
            while let Ok(message) = self.messages.try_recv() {
                self.on_message(message)?;
            }
            let env_steps = self.env_steps();
            match finishing {
                None => {
                    let interrupted = self.coordination.stopping();
                    let elapsed = self.reporter.elapsed();
                    if let Some(reason) = self.schedule.stop_reason(env_steps, elapsed, interrupted)
                    {
                        self.begin_finishing(reason, env_steps)?;
                        if self.evaluation.is_none() || self.coordination.stopping() {
                            break; // no final evaluation to wait for
                        }
                        finishing = Some(Instant::now());
                    } else if self.evaluation.is_none() && self.schedule.evaluation_due(env_steps) {
                        self.start_evaluation(env_steps)?;
                    }
                }
                Some(since) => {
                    let timed_out = since.elapsed() > FINAL_EVAL_TIMEOUT;
                    if timed_out {
                        warn!("the final evaluation did not finish in time; stopping without it");
                    }
                    if self.evaluation.is_none() || self.coordination.stopping() || timed_out {
                        break;
                    }
                }
            }
            let update_due = self.update_due(env_steps);
            if finishing.is_none() && update_due {
                self.update(env_steps)?;
            } else if !self.wait_for_message()? {
                break; // every actor is gone
            }
            self.reporter
                .show(env_steps, self.sac.updates, self.last_stats.alpha);
            if self.schedule.status_due(Instant::now()) {
                self.reporter.status(env_steps, self.sac.updates);
            }
            if self.schedule.checkpoint_due(env_steps) {
                self.checkpoint()?;
            }
        }
        self.finish()
    }

    fn begin_finishing(&mut self, reason: StopReason, env_steps: u64) -> Result<()> {
        info!(env_steps, ?reason, "finishing");
        if reason != StopReason::Interrupted && self.config.run.eval_episodes > 0 {
            // A final evaluation of the last weights (it replaces any round in progress).
            self.start_evaluation(env_steps)?;
        }
        Ok(())
    }

    fn start_evaluation(&mut self, env_steps: u64) -> Result<()> {
        self.evaluation = Some(EvaluationRound::start(
            &self.coordination,
            &self.sac.nets,
            env_steps,
            self.connected.clone(),
        )?);
        Ok(())
    }

    /// Whether an update is owed and the replay can serve one.
    fn update_due(&self, env_steps: u64) -> bool {
        let (_, steps) = self.config.sequence_shape();
        let ready = self.replay.can_sample(steps as usize);
        self.coordination
            .update_owed(env_steps, self.sac.updates, ready)
    }

    fn update(&mut self, env_steps: u64) -> Result<()> {
        let (sequences, steps) = self.config.sequence_shape();
        let prefix = self.config.prefix() as usize;
        let batch = sample_shifted(
            &self.replay,
            &mut self.state.rng,
            [sequences as usize, steps as usize, prefix],
            self.sac.nets.dims.image.map(|s| s.map(|d| d as usize)),
            self.config.sac.random_shift,
        );
        let resets_before = self.sac.resets.len();
        self.sac.set_lr_scale(self.config.lr_scale(env_steps));
        self.last_stats = self.sac.update(&batch);
        if self.sac.resets.len() > resets_before {
            let representation = self.config.sac.reset_representation;
            info!(
                env_steps,
                updates = self.sac.updates,
                representation,
                "networks reset"
            );
            self.metrics.write(&ResetRecord {
                env_steps,
                updates: self.sac.resets.last().copied().unwrap_or_default(),
                representation,
            })?;
        }
        let updates = self.sac.updates;
        self.coordination.set_updates(updates);
        if updates.is_multiple_of(self.config.run.weight_sync_every) {
            self.coordination.acting_copy().copy_from(&self.sac.nets)?;
        }
        if updates.is_multiple_of(LOG_EVERY_UPDATES) {
            let env_wait_share = self.coordination.env_wait_share();
            let record = self.reporter.train_record(
                &self.last_stats,
                env_steps,
                updates,
                env_wait_share,
                self.replay.transitions(),
            );
            self.metrics.write(&record)?;
        }
        Ok(())
    }

    /// Waits briefly for one message; false when every actor has gone.
    fn wait_for_message(&mut self) -> Result<bool> {
        let waited = Instant::now();
        let going_on = match self.messages.recv_timeout(IDLE_WAIT) {
            Ok(message) => {
                self.on_message(message)?;
                true
            }
            Err(RecvTimeoutError::Timeout) => true,
            Err(RecvTimeoutError::Disconnected) => false,
        };
        // Handling what arrived counts as waiting: the learner had nothing to update.
        self.reporter.waited(waited.elapsed());
        Ok(going_on)
    }

    fn on_message(&mut self, message: ActorMessage) -> Result<()> {
        match message {
            ActorMessage::Episode {
                worker,
                session,
                finished,
            } => self.on_episode(worker, session, *finished),
            ActorMessage::Evaluation {
                worker,
                round,
                successes,
            } => self.on_evaluation(worker, round, &successes),
            ActorMessage::Connected {
                worker,
                session,
                address,
            } => {
                self.connected.insert(worker);
                self.worker_event(worker, session, "connected", ("address", address))
            }
            ActorMessage::Dropped {
                worker,
                session,
                error,
            } => {
                self.worker_gone(worker)?;
                self.worker_event(worker, session, "dropped", ("dropped", error))
            }
            ActorMessage::Retired {
                worker,
                session,
                reason,
            } => {
                self.worker_gone(worker)?;
                self.worker_event(worker, session, "retired", ("reason", reason))
            }
        }
    }

    /// A `worker` record: the slot, its Session, what happened, and one detail.
    fn worker_event(
        &mut self,
        worker: usize,
        session: u64,
        event: &'static str,
        (key, detail): (&str, String),
    ) -> Result<()> {
        let mut record = WorkerRecord {
            env_steps: self.env_steps(),
            worker,
            session,
            event,
            ..Default::default()
        };
        *match key {
            "address" => &mut record.address,
            "dropped" => &mut record.dropped,
            _ => &mut record.reason,
        } = Some(detail);
        self.metrics.write(&record)
    }

    /// A worker without a Session: an evaluation round no longer waits for it.
    fn worker_gone(&mut self, worker: usize) -> Result<()> {
        self.connected.remove(&worker);
        let result = self.evaluation.as_mut().and_then(|e| e.forget(worker));
        if let Some(result) = result {
            self.close_evaluation(&result)?;
        }
        Ok(())
    }

    fn close_evaluation(&mut self, result: &EvaluationResult) -> Result<()> {
        if let Some(evaluation) = self.evaluation.take() {
            self.coordination.close_evaluation(evaluation.round);
        }
        self.record_evaluation(result)
    }

    fn on_episode(&mut self, worker: usize, session: u64, finished: FinishedEpisode) -> Result<()> {
        let placed = self.replay.push(&finished.episode);
        if let Some(store) = self.store.as_mut() {
            // A failed write ends the run here, before any checkpoint could count it.
            store.append(placed.id, placed.first_frame, &finished.episode)?;
        }
        self.state.counters.episodes += 1;
        // The status line's score: success, or the return where the env reports none; of the
        // policy's episodes only (an episode the env played itself scores its script).
        if finished.executed_steps == 0 {
            self.reporter
                .recent
                .push(action::episode_score(finished.success, finished.ret));
        }
        let env_steps = self.env_steps();
        self.metrics.write(&EpisodeRecord {
            env_steps,
            ret: finished.ret,
            success: finished.success,
            worker,
            session,
            steps: finished.episode.transitions(),
            executed_steps: finished.executed_steps,
        })
    }

    fn on_evaluation(&mut self, worker: usize, round: u64, successes: &[f64]) -> Result<()> {
        let Some(evaluation) = self.evaluation.as_mut().filter(|e| e.round == round) else {
            return Ok(()); // a round that was replaced (by the final one)
        };
        if let Some(result) = evaluation.add(worker, successes) {
            self.close_evaluation(&result)?;
        }
        Ok(())
    }

    fn record_evaluation(&mut self, result: &EvaluationResult) -> Result<()> {
        self.metrics.write(&EvalRecord {
            env_steps: result.env_steps,
            success_mean: result.mean,
            success_std: result.std,
            episodes: result.episodes,
        })?;
        info!(
            env_steps = result.env_steps,
            success = result.mean,
            std = result.std,
            episodes = result.episodes,
            "evaluation"
        );
        self.last_eval = Some(result.mean);
        if result.beats(self.state.best.as_ref()) {
            let best = result.as_best(CODE_VERSION);
            let nets = self.coordination.evaluation_copy();
            checkpoint::save_best(&self.run, &nets, &best)?;
            info!(
                env_steps = result.env_steps,
                success = result.mean,
                "new best evaluation: kept in best/"
            );
            self.state.best = Some(best);
        }
        Ok(())
    }

    fn checkpoint(&mut self) -> Result<()> {
        let started = Instant::now();
        let counters = &mut self.state.counters;
        counters.env_steps = self.coordination.env_steps();
        counters.updates = self.sac.updates;
        counters.resets = self.coordination.reset_counts();
        // Torch's generator restarts from a seed the checkpoint records, so that a run
        // resumed from it draws what this one goes on to draw.
        let torch_seed = rand::RngCore::next_u64(&mut self.state.rng);
        tch::manual_seed(torch_seed as i64);
        self.state.torch_seed = Some(torch_seed);
        let stored = self.store.as_mut().map(|store| (store, &self.replay));
        checkpoint::save_with_replay(&self.run, &self.sac, &mut self.state, stored)?;
        self.metrics.write(&CheckpointRecord {
            env_steps: self.state.counters.env_steps,
            seconds: started.elapsed().as_secs_f64(),
            replay: self.replay.transitions(),
            replay_disk_bytes: self.store.as_ref().map_or(0, ReplayStore::disk_bytes),
        })?;
        if self.config.keeps_checkpoint(self.state.counters.env_steps) {
            checkpoint::keep_copy(&self.run, self.state.counters.env_steps)?;
        }
        self.metrics.flush()
    }

    fn finish(mut self) -> Result<Summary> {
        self.coordination.request_stop();
        self.checkpoint()?;
        checkpoint::save_last(
            &self.run,
            &self.sac.nets,
            &checkpoint::LastWeights {
                env_steps: self.state.counters.env_steps,
                updates: self.sac.updates,
                code_version: CODE_VERSION.into(),
            },
        )?;
        self.reporter.finish();
        let summary = Summary {
            env_steps: self.env_steps(),
            updates: self.sac.updates,
            episodes: self.state.counters.episodes,
            wall_s: self.reporter.elapsed().as_secs_f64(),
            train_success: self.reporter.recent.mean(),
            eval_success: self.last_eval,
            best_eval: self.state.best.clone(),
            replay_disk_bytes: self.store.as_ref().map(ReplayStore::disk_bytes),
            replay_compression: self
                .store
                .as_ref()
                .map(|s| s.sizes())
                .filter(|s| s.stored > 0)
                .map(|s| s.raw as f64 / s.stored as f64),
        };
        std::fs::write(
            self.run.summary(),
            serde_json::to_string_pretty(&summary).unwrap_or_default(),
        )?;
        Ok(summary)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::networks::{Dims, Networks, VALVE};
    use crate::config::ModelKind;
    use crate::rng::{stream, Purpose};

    fn wait_until(what: &str, condition: impl Fn() -> bool) {
        let started = Instant::now();
        while !condition() {
            assert!(started.elapsed() < Duration::from_secs(60), "{what}");
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// The update thread alone, fed by hand: it updates as many times as it owes, asks for
    /// a final evaluation when the steps are done, keeps the evaluated weights as the best,
    /// and leaves a checkpoint, metrics and a summary.
    #[test]
    fn the_learner_updates_what_it_owes_and_finishes_with_an_evaluation() {
        let mut config = Config::default();
        config.model.kind = ModelKind::Sac;
        config.sac.batch = 32;
        config.sac.warmup_steps = 0;
        config.run.steps = 1000;
        config.run.eval_every = 0;
        config.run.eval_episodes = 2;
        config.run.keep_checkpoints = true;
        let dims = Dims {
            privileged: 0,
            ..VALVE
        };
        let out = std::env::temp_dir().join(format!("vacm-learner-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        std::fs::create_dir_all(&out).unwrap();
        let sac = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], tch::Device::Cpu);
        let nets = || Networks::new(&config, &dims, tch::Device::Cpu);
        let coordination = Arc::new(Coordination::new(&config, (0, 0, 0), &[3], nets(), nets()));
        let (sender, messages) = crossbeam_channel::bounded(16);
        let layout = nets().replay_layout();
        let learner = Learner::new(LearnerParts {
            config: config.clone(),
            coordination: coordination.clone(),
            messages,
            state: checkpoint::State::fresh(stream(0, Purpose::Learner, 0), 1),
            replay: Replay::new(layout, config.sac.replay_capacity),
            store: Some(ReplayStore::create(&RunDir::new(&out).replay(), layout).unwrap()),
            restored: None,
            sac,
            run: RunDir::new(&out),
            progress: false,
            reports_success: true,
        })
        .unwrap();
        let thread = std::thread::spawn(move || learner.run());
        let mut rng = stream(1, Purpose::Learner, 0);
        sender
            .send(ActorMessage::Connected {
                worker: 0,
                session: 1,
                address: "test".into(),
            })
            .unwrap();
        for _ in 0..3 {
            let finished = FinishedEpisode {
                episode: crate::algo::replay::fixtures::random_episode(layout, &mut rng),
                success: 0.5,
                ret: 1.0,
                executed_steps: 0,
            };
            sender
                .send(ActorMessage::Episode {
                    worker: 0,
                    session: 1,
                    finished: Box::new(finished),
                })
                .unwrap();
        }
        coordination.count_env_steps(250);
        wait_until("250 updates", || coordination.updates() >= 250);
        std::thread::sleep(Duration::from_millis(100));
        assert_eq!(coordination.updates(), 250, "no more than owed");
        coordination.count_env_steps(750);
        wait_until("the final evaluation round", || {
            coordination.evaluations_opened() == 1
        });
        sender
            .send(ActorMessage::Evaluation {
                worker: 0,
                round: 1,
                successes: vec![0.8, 0.6],
            })
            .unwrap();
        let summary = thread.join().unwrap().unwrap();
        assert_eq!(
            (summary.env_steps, summary.updates, summary.episodes),
            (1000, 250, 3)
        );
        assert_eq!(summary.eval_success, Some(0.7));
        assert_eq!(summary.best_eval.as_ref().unwrap().success, 0.7);
        assert_eq!(summary.best_eval.unwrap().updates, 250);
        let saved: checkpoint::State = serde_json::from_str(
            &std::fs::read_to_string(RunDir::new(&out).checkpoint().join("state.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(saved.counters.updates, 250);
        assert_eq!(saved.counters.resets, [3]);
        // The three episodes are stored, and the checkpoint covers exactly them.
        let coverage = saved
            .replay
            .expect("the checkpoint covers the stored replay");
        assert_eq!((coverage.next_episode, coverage.first_live), (3, 0));
        assert_eq!(coverage.transitions, 240);
        let (_, restored, _) = ReplayStore::restore(
            &RunDir::new(&out).replay(),
            layout,
            config.sac.replay_capacity,
            &coverage,
        )
        .unwrap();
        assert_eq!(restored.transitions(), 240);
        let metrics = std::fs::read_to_string(out.join("metrics.jsonl")).unwrap();
        let kinds: Vec<String> = metrics
            .lines()
            .map(|l| {
                serde_json::from_str::<serde_json::Value>(l).unwrap()["kind"]
                    .as_str()
                    .unwrap()
                    .to_string()
            })
            .collect();
        assert_eq!(kinds.iter().filter(|k| *k == "episode").count(), 3);
        assert_eq!(kinds.iter().filter(|k| *k == "train").count(), 2); // every 100 updates
        assert_eq!(kinds.iter().filter(|k| *k == "eval").count(), 1);
        assert!(out.join("best/model.safetensors").exists() && out.join("summary.json").exists());
        assert!(
            out.join("last/model.safetensors").exists(),
            "the final weights are kept"
        );
        std::fs::remove_dir_all(out).unwrap();
    }
}
