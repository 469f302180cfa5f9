//! What a run shows while it trains: the progress bar (on a terminal), a status line every
//! 30 s in the log, and the fields of the `train` metric records.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use crate::runtime::metrics::TrainRecord;
use indicatif::{ProgressBar, ProgressStyle};
use tracing::{info, warn};

use crate::algo::sac::UpdateStats;

/// Training episodes the reported success is averaged over.
pub const RECENT_EPISODES: usize = 20;

/// Mean success of the last `RECENT_EPISODES` training episodes.
#[derive(Clone, Debug, Default)]
pub struct RecentSuccess {
    values: VecDeque<f64>,
}

impl RecentSuccess {
    pub fn push(&mut self, success: f64) {
        self.values.push_back(success);
        if self.values.len() > RECENT_EPISODES {
            self.values.pop_front();
        }
    }

    /// NaN before the first episode.
    pub fn mean(&self) -> f64 {
        if self.values.is_empty() {
            f64::NAN
        } else {
            self.values.iter().sum::<f64>() / self.values.len() as f64
        }
    }
}

/// Rates since this invocation started (a resumed run counts from its resume).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rates {
    pub env_steps_per_s: f64,
    pub updates_per_s: f64,
    /// Seconds until `total` env steps at the current rate.
    pub eta_s: f64,
}

impl Rates {
    pub fn new(env_steps: (u64, u64), updates: (u64, u64), total: u64, wall: Duration) -> Self {
        let wall = wall.as_secs_f64().max(1e-9);
        let env_steps_per_s = env_steps.1.saturating_sub(env_steps.0) as f64 / wall;
        Self {
            env_steps_per_s,
            updates_per_s: updates.1.saturating_sub(updates.0) as f64 / wall,
            eta_s: total.saturating_sub(env_steps.1) as f64 / env_steps_per_s.max(1e-9),
        }
    }
}

/// How far back the wall-time forecast's rate looks. A status line's 30-s rate swung from
/// 9 to 40 env steps/s on a shared machine (another process's build, the hypervisor's
/// steal), and a forecast from it turned short and back ten times in one run.
pub const FORECAST_WINDOW: Duration = Duration::from_secs(600);

/// The env-step rate over the status lines of the last `span` (over all of them until that
/// much has passed). A zero span is the rate since the previous line, which the status
/// line's ETA uses: the rate since the start counts the warm-up's random steps, which come
/// without updates and run several times faster, so an ETA from it said half the time left
/// early in a run. [`FORECAST_WINDOW`] is the wall-time forecast's.
#[derive(Clone, Debug)]
pub struct RateWindow {
    span: Duration,
    samples: VecDeque<(Instant, u64)>,
}

impl RateWindow {
    pub fn new(span: Duration, at: Instant, env_steps: u64) -> Self {
        Self {
            span,
            samples: VecDeque::from([(at, env_steps)]),
        }
    }

    /// Adds a status line's count and returns the env-step rate over the window that ends
    /// at it, with the ETA to `total` at that rate (`updates_per_s` is not tracked here and
    /// reads 0).
    pub fn advance(&mut self, at: Instant, env_steps: u64, total: u64) -> Rates {
        self.samples.push_back((at, env_steps));
        // Keep the newest sample at or before the window's start, so the rate spans it all.
        while self.samples.len() > 2 && at.saturating_duration_since(self.samples[1].0) >= self.span
        {
            self.samples.pop_front();
        }
        let (first_at, first_steps) = self.samples[0];
        Rates::new(
            (first_steps, env_steps),
            (0, 0),
            total,
            at.saturating_duration_since(first_at),
        )
    }
}

/// The env steps a run stands at when its wall-time limit ends it, if it keeps the rate it
/// has: `None` when the budget (`total`) comes first. Said in the log, so that a run set a
/// limit too short for its machine shows it early, not at the end.
fn steps_at_limit(
    env_steps: u64,
    env_steps_per_s: f64,
    total: u64,
    elapsed: Duration,
    limit: Duration,
) -> Option<u64> {
    let left = limit.saturating_sub(elapsed).as_secs_f64();
    let reached = env_steps as f64 + env_steps_per_s.max(0.0) * left;
    (reached < total as f64).then_some(reached as u64)
}

/// The learner's reporting: progress bar, status lines, train-record fields.
pub struct Reporter {
    bar: ProgressBar,
    started: Instant,
    start_env_steps: u64,
    start_updates: u64,
    total_steps: u64,
    /// Time the learner waited for data.
    waited: Duration,
    /// The status line's rate: since the previous line.
    window: RateWindow,
    /// The forecast's rate: over the last [`FORECAST_WINDOW`].
    forecast_window: RateWindow,
    /// `run.wall_time_limit_s`, counted from this invocation's start.
    wall_time_limit: Option<Duration>,
    /// Whether the last forecast ran out of wall time before the budget.
    short_at_limit: bool,
    pub recent: RecentSuccess,
    /// Whether `recent` averages successes (the env reports them) or episode returns.
    reports_success: bool,
}

impl Reporter {
    pub fn new(
        progress: bool,
        total_steps: u64,
        env_steps: u64,
        updates: u64,
        reports_success: bool,
    ) -> Self {
        let bar = if progress {
            ProgressBar::new(total_steps)
        } else {
            ProgressBar::hidden()
        };
        bar.set_style(
            ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] {pos}/{len} env steps ({per_sec}, ETA {eta}) {msg}",
            )
            .expect("template")
            .progress_chars("=> "),
        );
        bar.set_position(env_steps);
        let started = Instant::now();
        Self {
            bar,
            started,
            start_env_steps: env_steps,
            start_updates: updates,
            total_steps,
            waited: Duration::ZERO,
            window: RateWindow::new(Duration::ZERO, started, env_steps),
            forecast_window: RateWindow::new(FORECAST_WINDOW, started, env_steps),
            wall_time_limit: None,
            short_at_limit: false,
            recent: RecentSuccess::default(),
            reports_success,
        }
    }

    /// Status lines also forecast where this limit stops the run (none: no forecast).
    pub fn with_wall_time_limit(mut self, limit: Option<Duration>) -> Self {
        self.wall_time_limit = limit;
        self
    }

    pub fn elapsed(&self) -> Duration {
        self.started.elapsed()
    }

    pub fn waited(&mut self, time: Duration) {
        self.waited += time;
    }

    pub fn rates(&self, env_steps: u64, updates: u64) -> Rates {
        Rates::new(
            (self.start_env_steps, env_steps),
            (self.start_updates, updates),
            self.total_steps,
            self.elapsed(),
        )
    }

    /// The progress bar's position and message.
    pub fn show(&self, env_steps: u64, updates: u64, alpha: f64) {
        self.bar.set_position(env_steps.min(self.total_steps));
        self.bar.set_message(format!(
            "{} {} | updates {updates} | alpha {alpha:.3}",
            if self.reports_success {
                "success"
            } else {
                "return"
            },
            recent_score(self.recent.mean())
        ));
    }

    /// One status line in the log: the env-step rate since the last one, and the ETA at it.
    pub fn status(&mut self, env_steps: u64, updates: u64) {
        let now = Instant::now();
        let rates = self.window.advance(now, env_steps, self.total_steps);
        let forecast_rate = self
            .forecast_window
            .advance(now, env_steps, self.total_steps)
            .env_steps_per_s;
        let recent = recent_score(self.recent.mean());
        let rate = format!("{:.1}/s", rates.env_steps_per_s);
        let eta_s = rates.eta_s as u64;
        // Two fields, so that a success is never read as a return or the other way round.
        if self.reports_success {
            info!(env_steps, updates, success = recent, rate, eta_s, "status");
        } else {
            info!(
                env_steps,
                updates,
                episode_return = recent,
                rate,
                eta_s,
                "status"
            );
        }
        self.forecast_limit(env_steps, forecast_rate);
    }

    /// A warning when the last 10 minutes' rate ([`FORECAST_WINDOW`]) would leave the run
    /// short of its budget at its wall-time limit, once each time the forecast turns short
    /// (rates wander with the machine's load), and a line when it turns back.
    fn forecast_limit(&mut self, env_steps: u64, env_steps_per_s: f64) {
        let Some(limit) = self.wall_time_limit else {
            return;
        };
        let at_limit = steps_at_limit(
            env_steps,
            env_steps_per_s,
            self.total_steps,
            self.elapsed(),
            limit,
        );
        match (at_limit, self.short_at_limit) {
            (Some(stops_at), false) => warn!(
                stops_at,
                budget = self.total_steps,
                limit_s = limit.as_secs_f64(),
                rate_10min = format!("{env_steps_per_s:.1}/s"),
                "at this rate the wall-time limit (run.wall_time_limit_s) ends the run short of \
                 its budget"
            ),
            (None, true) => info!(
                budget = self.total_steps,
                "at this rate the run reaches its budget within its wall-time limit"
            ),
            _ => {}
        }
        self.short_at_limit = at_limit.is_some();
    }

    /// A `train` record. `env_wait_share` comes from the actors: the share of their time
    /// they waited for the learner.
    pub fn train_record(
        &self,
        stats: &UpdateStats,
        env_steps: u64,
        updates: u64,
        env_wait_share: f64,
        replay: usize,
    ) -> TrainRecord {
        let rates = self.rates(env_steps, updates);
        let wall = self.elapsed().as_secs_f64().max(1e-9);
        TrainRecord {
            env_steps,
            updates,
            stats: stats.clone(),
            env_steps_per_s: rates.env_steps_per_s,
            updates_per_s: rates.updates_per_s,
            learner_wait_share: self.waited.as_secs_f64() / wall,
            env_wait_share,
            replay,
        }
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// The recent score as shown: `-` until an episode has ended (after a start or a resume the
/// window is empty, and `NaN` reads like a fault).
fn recent_score(mean: f64) -> String {
    if mean.is_nan() {
        "-".to_string()
    } else {
        format!("{mean:.3}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recent_success_averages_the_last_episodes() {
        let mut recent = RecentSuccess::default();
        assert!(recent.mean().is_nan());
        for i in 0..(RECENT_EPISODES + 5) {
            recent.push(if i < 5 { 0.0 } else { 1.0 });
        }
        assert_eq!(recent.mean(), 1.0);
        recent.push(0.0);
        assert!((recent.mean() - 0.95).abs() < 1e-12);
    }

    #[test]
    fn an_empty_window_shows_a_dash_not_nan() {
        assert_eq!(recent_score(RecentSuccess::default().mean()), "-");
        assert_eq!(recent_score(0.25), "0.250");
    }

    #[test]
    fn rates_count_from_the_start_of_the_invocation() {
        let rates = Rates::new((1000, 3000), (0, 500), 10_000, Duration::from_secs(100));
        assert_eq!(rates.env_steps_per_s, 20.0);
        assert_eq!(rates.updates_per_s, 5.0);
        assert_eq!(rates.eta_s, 350.0);
    }

    #[test]
    fn the_status_rate_counts_only_the_last_interval() {
        let start = Instant::now();
        let mut window = RateWindow::new(Duration::ZERO, start, 0);
        // A fast warm-up, then a slower stretch: the second rate is the slow one alone.
        let total = 3600;
        let first = window.advance(start + Duration::from_secs(10), 1000, total);
        assert_eq!(first.env_steps_per_s, 100.0);
        let second = window.advance(start + Duration::from_secs(40), 1600, total);
        assert_eq!(second.env_steps_per_s, 20.0);
        assert_eq!(second.eta_s, 100.0);
        // No time passed: no division by zero.
        let third = window.advance(start + Duration::from_secs(40), 1600, total);
        assert!(third.env_steps_per_s.is_finite());
    }

    #[test]
    fn the_limit_forecast_says_where_a_run_stops_short_and_nothing_when_it_fits() {
        let minute = Duration::from_secs(60);
        // 20 env steps/s with 50 minutes left: 60,000 more.
        let short = steps_at_limit(30_000, 20.0, 120_000, 10 * minute, 60 * minute);
        assert_eq!(short, Some(90_000));
        assert_eq!(
            steps_at_limit(30_000, 40.0, 120_000, 10 * minute, 60 * minute),
            None
        );
        // Past the limit, or with no rate yet, the run stays where it is.
        assert_eq!(
            steps_at_limit(30_000, 20.0, 120_000, 70 * minute, 60 * minute),
            Some(30_000)
        );
        assert_eq!(
            steps_at_limit(30_000, 0.0, 120_000, Duration::ZERO, 60 * minute),
            Some(30_000)
        );
    }

    #[test]
    fn the_forecast_rate_spans_the_last_ten_minutes() {
        let start = Instant::now();
        let mut history = RateWindow::new(FORECAST_WINDOW, start, 0);
        let at = |s: u64| start + Duration::from_secs(s);
        let mut push = |at: Instant, steps: u64| history.advance(at, steps, 0).env_steps_per_s;
        // Before ten minutes: the rate since the start.
        assert_eq!(push(at(30), 300), 10.0);
        // 30-s windows alternating 10 and 30 env steps/s read as their mean, 20.
        let mut steps = 300;
        let mut rate = 0.0;
        for i in 1..40u64 {
            steps += if i % 2 == 0 { 300 } else { 900 };
            rate = push(at(30 + 30 * i), steps);
        }
        assert!((rate - 20.0).abs() < 1.0, "{rate}");
        // A stall longer than the window: the rate falls to the stall's, 0.
        assert_eq!(push(at(30 + 30 * 40 + 700), steps), 0.0);
        // A repeated instant divides by nothing.
        assert!(push(at(30 + 30 * 40 + 700), steps).is_finite());
    }

    #[test]
    fn the_forecast_turns_short_and_back_with_the_rate() {
        let mut reporter = Reporter::new(false, 1_000_000, 0, 0, true)
            .with_wall_time_limit(Some(Duration::from_secs(3600)));
        reporter.forecast_limit(1000, 1.0);
        assert!(reporter.short_at_limit);
        reporter.forecast_limit(2000, 1e6);
        assert!(!reporter.short_at_limit);
        let mut unlimited = Reporter::new(false, 1_000_000, 0, 0, true);
        unlimited.forecast_limit(1000, 1.0);
        assert!(!unlimited.short_at_limit);
    }

    #[test]
    fn train_records_carry_the_update_and_the_rates() {
        let reporter = Reporter::new(false, 100, 0, 0, true);
        let stats = UpdateStats {
            critic_loss: 1.5,
            ..Default::default()
        };
        let record = reporter.train_record(&stats, 40, 10, 0.25, 123);
        let fields = serde_json::to_value(&record).unwrap();
        assert_eq!(fields["critic_loss"], 1.5);
        assert_eq!(fields["env_steps"], 40);
        assert_eq!(fields["replay"], 123);
        assert_eq!(fields["env_wait_share"], 0.25);
        assert!(fields["updates_per_s"].as_f64().unwrap() > 0.0);
    }
}
