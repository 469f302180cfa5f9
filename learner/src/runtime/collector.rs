//! One env's episode as it is played: each frame with its vector, privileged state and the
//! LSTM state acting had before it, each transition's action, reward and termination. The
//! learner gets the episode whole, when it ends.

use crate::algo::replay::{Episode, Layout};

/// One observed frame of one env.
#[derive(Clone, Copy, Debug)]
pub struct Frame<'a> {
    pub image: &'a [u8],
    pub vector: &'a [f32],
    pub privileged: &'a [f32],
}

/// What one step did in one env.
#[derive(Clone, Copy, Debug)]
pub struct Transition<'a> {
    /// LSTM (h, c) acting had before the frame it acted on (empty without memory).
    pub state_before: &'a [f32],
    /// The action in the squashed space [-1, 1].
    pub action: &'a [f32],
    pub reward: f32,
    pub terminal: bool,
    /// The env's `success` info for this step, when it reports one.
    pub success: Option<f64>,
    /// The env executed another action than ours (`action` is the one it executed).
    pub executed_other: bool,
}

/// An episode handed to the learner.
#[derive(Debug)]
pub struct FinishedEpisode {
    pub episode: Episode,
    /// Mean of the steps' success rates (eqs. 6-8); NaN if the env reports none.
    pub success: f64,
    /// Sum of the rewards (eq. 5).
    pub ret: f64,
    /// Transitions whose action the env executed in place of ours.
    pub executed_steps: usize,
}

#[derive(Debug)]
pub struct EpisodeCollector {
    layout: Layout,
    episode: Episode,
    successes: Vec<f64>,
    executed_steps: usize,
}

impl EpisodeCollector {
    /// A new episode from its first frame.
    pub fn start(layout: Layout, first: Frame) -> Self {
        let mut collector = Self {
            layout,
            episode: Episode::default(),
            successes: vec![],
            executed_steps: 0,
        };
        collector.observe(first);
        collector
    }

    /// Appends a frame (the one the next transition acts on).
    pub fn observe(&mut self, frame: Frame) {
        debug_assert_eq!(frame.image.len(), self.layout.image);
        debug_assert_eq!(frame.vector.len(), self.layout.vector);
        let episode = &mut self.episode;
        episode.images.extend_from_slice(frame.image);
        episode.vector.extend_from_slice(frame.vector);
        episode.privileged.extend_from_slice(frame.privileged);
    }

    /// Appends a transition from the last observed frame.
    pub fn record(&mut self, step: Transition) {
        let episode = &mut self.episode;
        episode.states.extend_from_slice(step.state_before);
        episode.actions.extend_from_slice(step.action);
        episode.rewards.push(step.reward);
        episode.terminal.push(step.terminal);
        if let Some(success) = step.success {
            self.successes.push(success);
        }
        self.executed_steps += usize::from(step.executed_other);
    }

    pub fn transitions(&self) -> usize {
        self.episode.transitions()
    }

    /// The episode, closed by its last frame (which gets a zero LSTM state: nothing acts
    /// on it).
    pub fn finish(mut self, last: Frame) -> FinishedEpisode {
        self.observe(last);
        let state = self.layout.state;
        self.episode.states.extend(std::iter::repeat_n(0.0, state));
        let ret = self.episode.rewards.iter().map(|&r| r as f64).sum();
        let success = if self.successes.is_empty() {
            f64::NAN
        } else {
            self.successes.iter().sum::<f64>() / self.successes.len() as f64
        };
        FinishedEpisode {
            episode: self.episode,
            success,
            ret,
            executed_steps: self.executed_steps,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::replay::Replay;

    const LAYOUT: Layout = Layout {
        image: 4,
        vector: 2,
        privileged: 1,
        state: 2,
        action: 3,
    };

    fn frame(i: u8) -> (Vec<u8>, Vec<f32>, Vec<f32>) {
        (vec![i; 4], vec![i as f32; 2], vec![-(i as f32)])
    }

    #[test]
    fn a_collected_episode_has_consistent_lengths_and_fits_the_replay() {
        let (image, vector, privileged) = frame(0);
        let mut collector = EpisodeCollector::start(
            LAYOUT,
            Frame {
                image: &image,
                vector: &vector,
                privileged: &privileged,
            },
        );
        for t in 1..=5u8 {
            collector.record(Transition {
                state_before: &[t as f32, 0.5],
                action: &[0.1, 0.2, 0.3],
                reward: 2.0,
                terminal: false,
                success: Some(t as f64 / 10.0),
                executed_other: t == 2,
            });
            if t < 5 {
                let (image, vector, privileged) = frame(t);
                collector.observe(Frame {
                    image: &image,
                    vector: &vector,
                    privileged: &privileged,
                });
            }
        }
        assert_eq!(collector.transitions(), 5);
        let (image, vector, privileged) = frame(5);
        let finished = collector.finish(Frame {
            image: &image,
            vector: &vector,
            privileged: &privileged,
        });
        let episode = &finished.episode;
        assert_eq!(episode.images.len(), 6 * LAYOUT.image);
        assert_eq!(episode.vector.len(), 6 * LAYOUT.vector);
        assert_eq!(episode.privileged.len(), 6 * LAYOUT.privileged);
        assert_eq!(episode.states.len(), 6 * LAYOUT.state);
        assert_eq!(episode.actions.len(), 5 * LAYOUT.action);
        // Frame t is the t-th observed; the final frame's LSTM state is zero.
        assert_eq!(episode.images[5 * 4], 5);
        assert_eq!(&episode.states[10..], &[0.0, 0.0]);
        assert_eq!(finished.ret, 10.0);
        assert!((finished.success - 0.3).abs() < 1e-12);
        assert_eq!(finished.executed_steps, 1);
        let mut replay = Replay::new(LAYOUT, 100);
        replay.push(episode); // asserts every length
        assert_eq!(replay.transitions(), 5);
    }
}
