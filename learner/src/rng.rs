//! Seeded randomness: one generator per purpose, all derived from the run's seed.
//!
//! Every purpose gets its own Xoshiro256++ stream (`rand_xoshiro`, serialisable, so the
//! learner's generator is checkpointed): the run seed is expanded into the generator's state
//! and the stream is moved `long_jump` (2^192 draws) once per purpose and `jump` (2^128
//! draws) once per index (a worker slot), so no two uses ever share draws.
//!
//! Env reset seeds come from such streams too, each purpose in its own range, so a seed says
//! what it was for and purposes can never collide whatever K, the number of workers or the
//! length of the run:
//!
//! | purpose | range |
//! | --- | --- |
//! | training episodes | `[0, 2^61)` |
//! | in-run evaluation rounds | `[2^61, 2^62)` |
//! | held-out evaluation after training | `[2^62, 2^62 + 2^61)` |

use std::ops::Range;

use rand::{Rng as _, RngCore, SeedableRng};
use rand_distr::StandardNormal;

/// The project's generator.
pub type Rng = rand_xoshiro::Xoshiro256PlusPlus;

/// What a generator is for; each is a stream of its own.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Purpose {
    /// Replay sampling, augmentation and the torch seed on resume (checkpointed).
    Learner,
    /// Exploration noise and random warm-up actions, per worker slot.
    Acting,
    /// Reset seeds of training episodes, per worker slot.
    TrainingResets,
    /// Reset seeds of the learner's evaluation rounds, per worker slot.
    EvaluationResets,
    /// Reset seeds of evaluations of a trained policy, per worker slot.
    HeldOutResets,
    /// `vacm eval --action-noise`: one stream per episode, indexed by nothing but its
    /// reset seed (taken as the generator's seed).
    ActionNoise,
}

impl Purpose {
    fn index(self) -> u64 {
        match self {
            Purpose::Learner => 0,
            Purpose::Acting => 1,
            Purpose::TrainingResets => 2,
            Purpose::EvaluationResets => 3,
            Purpose::HeldOutResets => 4,
            Purpose::ActionNoise => 5,
        }
    }

    /// Where the env seeds of this purpose lie (the reset purposes only).
    pub fn seed_range(self) -> Option<Range<i64>> {
        const SPAN: i64 = 1 << 61;
        match self {
            Purpose::TrainingResets => Some(0..SPAN),
            Purpose::EvaluationResets => Some(SPAN..2 * SPAN),
            Purpose::HeldOutResets => Some(2 * SPAN..3 * SPAN),
            Purpose::Learner | Purpose::Acting | Purpose::ActionNoise => None,
        }
    }
}

/// The generator for `purpose` and `index` (a worker slot; 0 where there is one).
pub fn stream(seed: u64, purpose: Purpose, index: u64) -> Rng {
    let mut rng = Rng::seed_from_u64(seed);
    for _ in 0..purpose.index() {
        rng.long_jump();
    }
    for _ in 0..index {
        rng.jump();
    }
    rng
}

/// `count` standard normal draws.
pub fn normals(rng: &mut impl RngCore, count: usize) -> Vec<f32> {
    (0..count).map(|_| rng.sample(StandardNormal)).collect()
}

/// `count` uniform draws in [low, high).
pub fn uniforms(rng: &mut impl RngCore, count: usize, low: f32, high: f32) -> Vec<f32> {
    (0..count).map(|_| rng.random_range(low..high)).collect()
}

/// Env reset seeds of one purpose and worker slot, in the purpose's range.
#[derive(Clone, Debug)]
pub struct EnvSeeds {
    rng: Rng,
    range: Range<i64>,
}

impl EnvSeeds {
    /// Panics for a purpose without a seed range (a programming error, not input).
    pub fn new(seed: u64, purpose: Purpose, worker: usize) -> Self {
        let range = purpose
            .seed_range()
            .expect("env seeds come from a reset purpose");
        Self {
            rng: stream(seed, purpose, worker as u64),
            range,
        }
    }

    /// The next `count` seeds.
    pub fn take(&mut self, count: usize) -> Vec<i64> {
        let span = (self.range.end - self.range.start) as u64;
        (0..count)
            .map(|_| self.range.start + (self.rng.next_u64() % span) as i64)
            .collect()
    }

    /// Skips `count` seeds (a resumed run continues where its resets left off).
    pub fn skip(&mut self, count: u64) {
        for _ in 0..count {
            self.rng.next_u64();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let draw = |purpose, index| stream(3, purpose, index).next_u64();
        assert_eq!(draw(Purpose::Acting, 1), draw(Purpose::Acting, 1));
        let all = [
            draw(Purpose::Learner, 0),
            draw(Purpose::Acting, 0),
            draw(Purpose::Acting, 1),
            draw(Purpose::TrainingResets, 0),
            draw(Purpose::EvaluationResets, 0),
            stream(4, Purpose::Learner, 0).next_u64(),
        ];
        let unique: std::collections::HashSet<_> = all.iter().collect();
        assert_eq!(unique.len(), all.len(), "{all:?}");
    }

    #[test]
    fn normals_are_standard() {
        let x = normals(&mut stream(3, Purpose::Acting, 0), 20_000);
        let mean = x.iter().sum::<f32>() / x.len() as f32;
        let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / x.len() as f32;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
        let u = uniforms(&mut stream(3, Purpose::Acting, 0), 1000, -1.0, 1.0);
        assert!(u.iter().all(|v| (-1.0..1.0).contains(v)));
    }

    #[test]
    fn env_seeds_stay_in_their_purpose_range_and_never_collide() {
        // 200 workers x 50 resets of K = 128 envs: far past where the old multipliers
        // (seed * 1_000_003 + worker * 100_003 + reset * K) collided.
        let mut seen = std::collections::HashSet::new();
        for worker in 0..200 {
            let mut seeds = EnvSeeds::new(0, Purpose::TrainingResets, worker);
            for _ in 0..50 {
                for seed in seeds.take(128) {
                    assert!(Purpose::TrainingResets
                        .seed_range()
                        .unwrap()
                        .contains(&seed));
                    assert!(seen.insert(seed), "seed {seed} drawn twice");
                }
            }
        }
        let evaluation = EnvSeeds::new(0, Purpose::EvaluationResets, 0).take(1000);
        assert!(evaluation
            .iter()
            .all(|s| Purpose::EvaluationResets.seed_range().unwrap().contains(s)));
        let held_out = EnvSeeds::new(0, Purpose::HeldOutResets, 0).take(1000);
        assert!(held_out
            .iter()
            .all(|s| Purpose::HeldOutResets.seed_range().unwrap().contains(s)));
    }

    #[test]
    fn skipping_resumes_the_same_sequence() {
        let mut whole = EnvSeeds::new(9, Purpose::TrainingResets, 2);
        let first = whole.take(12);
        let mut resumed = EnvSeeds::new(9, Purpose::TrainingResets, 2);
        resumed.skip(8);
        assert_eq!(resumed.take(4), first[8..]);
    }
}
