//! Exploration noise per training env: the standard-normal draws that the actor's Gaussian
//! scales by its standard deviation (`Choice::Explore`). Two kinds, both with standard
//! normal entries, so the policy's width means what it means with white noise:
//!
//! - AR(1) (`sac.noise_correlation`, the default): lag-one correlation rho, a memory of a
//!   few steps;
//! - coloured (`sac.noise_color`: beta > 0): each env's episode is one draw of a Gaussian
//!   process with power spectrum 1/f^beta over `sac.noise_horizon` steps (beta 1: pink
//!   noise, as in Eberhard et al. 2023, "Pink Noise Is All You Need"), so the noise carries
//!   every time scale up to the episode's, not only a few steps.

use std::f64::consts::PI;

use crate::config::SacConfig;
use crate::rng::{normals, Rng};

/// How the noise is correlated in time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum NoiseKind {
    /// AR(1) with lag-one correlation `rho` (0: white noise).
    Ar1 { rho: f32 },
    /// 1/f^`beta` noise over sequences of `horizon` steps, one a new episode; an episode
    /// longer than `horizon` goes on with a fresh sequence.
    Colored { beta: f64, horizon: usize },
}

impl NoiseKind {
    /// The kind the config asks for: coloured where `sac.noise_color` is set.
    pub fn of(sac: &SacConfig) -> Self {
        if sac.noise_color > 0.0 {
            Self::Colored {
                beta: sac.noise_color,
                horizon: sac.noise_horizon,
            }
        } else {
            Self::Ar1 {
                rho: sac.noise_correlation as f32,
            }
        }
    }
}

/// The noise of K envs, each `action_dim` entries a step.
pub struct Noise {
    kind: NoiseKind,
    /// K x du: this step's draws.
    pub values: Vec<f32>,
    action_dim: usize,
    /// Coloured noise: each env's sequence (horizon x du, step-major) and its next step.
    sequences: Vec<Vec<f32>>,
    next: Vec<usize>,
}

impl Noise {
    pub fn new(envs: usize, action_dim: usize, kind: NoiseKind, rng: &mut Rng) -> Self {
        let mut noise = Self {
            kind,
            values: vec![0.0; envs * action_dim],
            action_dim,
            sequences: vec![vec![]; envs],
            next: vec![0; envs],
        };
        match kind {
            NoiseKind::Ar1 { .. } => noise.values = normals(rng, envs * action_dim),
            NoiseKind::Colored { .. } => (0..envs).for_each(|env| noise.reset(env, rng)),
        }
        noise
    }

    /// The next step's draws of every env.
    pub fn advance(&mut self, rng: &mut Rng) {
        match self.kind {
            NoiseKind::Ar1 { rho } => {
                let fresh = normals(rng, self.values.len());
                let keep = (1.0 - rho * rho).sqrt();
                for (v, n) in self.values.iter_mut().zip(fresh) {
                    *v = rho * *v + keep * n;
                }
            }
            NoiseKind::Colored { horizon, .. } => {
                let du = self.action_dim;
                for env in 0..self.next.len() {
                    if self.next[env] == horizon {
                        self.reset(env, rng);
                    }
                    let step = self.next[env];
                    self.values[env * du..(env + 1) * du]
                        .copy_from_slice(&self.sequences[env][step * du..(step + 1) * du]);
                    self.next[env] += 1;
                }
            }
        }
    }

    /// A fresh draw for env `env` (a new episode).
    pub fn reset(&mut self, env: usize, rng: &mut Rng) {
        let du = self.action_dim;
        match self.kind {
            NoiseKind::Ar1 { .. } => {
                self.values[env * du..(env + 1) * du].copy_from_slice(&normals(rng, du));
            }
            NoiseKind::Colored { beta, horizon } => {
                let per_dim: Vec<Vec<f32>> = (0..du)
                    .map(|_| colored_sequence(beta, horizon, rng))
                    .collect();
                self.sequences[env] = (0..horizon)
                    .flat_map(|t| per_dim.iter().map(move |d| d[t]))
                    .collect();
                self.next[env] = 0;
            }
        }
    }
}

/// One sequence of `n` steps of Gaussian noise with power spectrum 1/f^`beta`, each entry
/// standard normal: the first half of a periodic sequence of 2n steps (`periodic_sequence`),
/// so that its last steps are not tied to its first by the transform's wrap-around (at
/// n steps the correlation at lag n - 1 would equal that at lag 1).
pub fn colored_sequence(beta: f64, n: usize, rng: &mut Rng) -> Vec<f32> {
    assert!(n >= 2, "a coloured sequence needs at least 2 steps");
    let mut sequence = periodic_sequence(beta, 2 * n, rng);
    sequence.truncate(n);
    sequence
}

/// A periodic sequence of `n` steps with power spectrum 1/f^`beta`, each entry standard
/// normal (Timmer and Koenig 1995: random Fourier coefficients of amplitude f^(-beta/2),
/// transformed back). Frequencies below 1/n take the lowest one's amplitude, so the
/// sequence has a random mean as well as slower and faster swings. `n` is tens to a few
/// thousand steps: the transform is a plain sum.
fn periodic_sequence(beta: f64, n: usize, rng: &mut Rng) -> Vec<f32> {
    let half = n / 2; // frequencies k / n for k = 0..=half
    let scale: Vec<f64> = (0..=half)
        .map(|k| (k.max(1) as f64 / n as f64).powf(-beta / 2.0))
        .collect();
    let real = normals(rng, half + 1);
    let imaginary = normals(rng, half + 1);
    // A real sequence: no imaginary part at f = 0, nor at the Nyquist frequency (even n);
    // every other coefficient stands for itself and its conjugate.
    let twice = |k: usize| !(k == 0 || (n.is_multiple_of(2) && k == half));
    // The real ones get sqrt(2) times the amplitude, as the pair's two parts together have
    // (beta 0 is then exactly white).
    let coefficient = |k: usize| -> (f64, f64) {
        if twice(k) {
            (real[k] as f64 * scale[k], imaginary[k] as f64 * scale[k])
        } else {
            (real[k] as f64 * scale[k] * std::f64::consts::SQRT_2, 0.0)
        }
    };
    // The variance of the inverse transform below, so each entry comes out with variance 1.
    // A coefficient counted twice contributes 2 (re cos - im sin), of variance
    // 4 scale^2; a real one itself, of variance 2 scale^2.
    let variance: f64 = (0..=half)
        .map(|k| if twice(k) { 4.0 } else { 2.0 } * scale[k] * scale[k])
        .sum::<f64>()
        / (n * n) as f64;
    let std = variance.sqrt();
    // The angles 2 pi k t / n repeat every n: one table of n cosines and sines serves them.
    let table: Vec<(f64, f64)> = (0..n)
        .map(|j| (2.0 * PI * j as f64 / n as f64).sin_cos())
        .collect();
    let terms: Vec<(f64, f64)> = (0..=half)
        .map(|k| {
            let (re, im) = coefficient(k);
            let count = if twice(k) { 2.0 } else { 1.0 };
            (count * re, count * im)
        })
        .collect();
    (0..n)
        .map(|t| {
            // k t mod n, stepped by t for each next k.
            let mut angle = 0;
            let mut sum = 0.0;
            for (re, im) in &terms {
                let (sin, cos) = table[angle];
                sum += re * cos - im * sin;
                angle += t;
                if angle >= n {
                    angle -= n;
                }
            }
            (sum / n as f64 / std) as f32
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{stream, Purpose};

    fn moments(series: &[f64]) -> (f64, f64, f64) {
        let n = series.len() as f64;
        let mean = series.iter().sum::<f64>() / n;
        let var = series.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
        let lag = series
            .windows(2)
            .map(|p| (p[0] - mean) * (p[1] - mean))
            .sum::<f64>()
            / (n - 1.0)
            / var;
        (mean, var, lag)
    }

    #[test]
    fn ar1_noise_is_standard_normal_with_the_configured_correlation() {
        let mut rng = stream(2, Purpose::Acting, 0);
        let mut noise = Noise::new(1, 1, NoiseKind::Ar1 { rho: 0.8 }, &mut rng);
        let mut series = vec![];
        for _ in 0..20_000 {
            noise.advance(&mut rng);
            series.push(noise.values[0] as f64);
        }
        let (mean, var, lag) = moments(&series);
        assert!(mean.abs() < 0.1 && (var - 1.0).abs() < 0.1, "{mean} {var}");
        assert!((lag - 0.8).abs() < 0.03, "lag-one correlation {lag}");
    }

    /// Entry (t) over many sequences: mean, variance; and the mean lag-one correlation
    /// within a sequence.
    fn colored_statistics(beta: f64, n: usize) -> (f64, f64, f64) {
        let mut rng = stream(3, Purpose::ActionNoise, 0);
        let sequences: Vec<Vec<f32>> = (0..2000)
            .map(|_| colored_sequence(beta, n, &mut rng))
            .collect();
        let all: Vec<f64> = sequences.iter().flatten().map(|&v| v as f64).collect();
        let (mean, var, _) = moments(&all);
        let lag = sequences
            .iter()
            .map(|s| s.windows(2).map(|p| (p[0] * p[1]) as f64).sum::<f64>() / (n - 1) as f64)
            .sum::<f64>()
            / sequences.len() as f64;
        (mean, var, lag / var)
    }

    #[test]
    fn coloured_noise_is_standard_normal_and_redder_with_beta() {
        let (mut last_lag, mut last_var) = (-1.0, 0.0);
        for beta in [0.0, 1.0, 2.0] {
            for n in [80, 81] {
                let (mean, var, lag) = colored_statistics(beta, n);
                assert!(mean.abs() < 0.05, "beta {beta}, n {n}: mean {mean}");
                assert!(
                    (var - 1.0).abs() < 0.05,
                    "beta {beta}, n {n}: variance {var}"
                );
                if n == 80 {
                    last_var = var;
                    assert!(
                        lag > last_lag + 0.2,
                        "beta {beta}: lag-one {lag} after {last_lag}"
                    );
                    last_lag = lag;
                }
            }
            if beta == 0.0 {
                // White: neighbouring steps uncorrelated.
                assert!(last_lag.abs() < 0.03, "white noise lag-one {last_lag}");
            }
        }
        assert!(
            last_lag > 0.9,
            "beta 2 (brown) should be smooth: {last_lag} ({last_var})"
        );
    }

    #[test]
    fn coloured_noise_plays_one_sequence_an_episode_and_a_fresh_one_after_a_reset() {
        let kind = NoiseKind::Colored {
            beta: 1.0,
            horizon: 5,
        };
        let mut rng = stream(4, Purpose::ActionNoise, 0);
        let mut noise = Noise::new(2, 3, kind, &mut rng);
        let first = noise.sequences[1].clone();
        assert_eq!(first.len(), 5 * 3);
        let mut played = vec![];
        for _ in 0..5 {
            noise.advance(&mut rng);
            played.extend_from_slice(&noise.values[3..6]);
        }
        assert_eq!(played, first, "env 1 plays its sequence step by step");
        // Past the horizon a fresh sequence starts; a reset starts one too.
        noise.advance(&mut rng);
        assert_ne!(noise.values[3..6], first[0..3]);
        assert_eq!(noise.values[3..6], noise.sequences[1][0..3]);
        noise.reset(0, &mut rng);
        noise.advance(&mut rng);
        assert_eq!(noise.values[0..3], noise.sequences[0][0..3]);
        // The same seed gives the same noise.
        let mut again = Noise::new(2, 3, kind, &mut stream(4, Purpose::ActionNoise, 0));
        assert_eq!(again.sequences[1], first);
        again.advance(&mut rng);
        assert_eq!(again.values[3..6], first[0..3]);
    }
}
