//! Sequence replay over whole episodes.
//!
//! Each frame is stored once, as uint8, beside its vector, privileged state and the LSTM
//! state acting had *before* it; transition t of an episode (action, reward, terminal)
//! sits in the slot of its first frame t, and the episode's last frame has none. Storage is
//! a ring of slots allocated in chunks as it fills (1e6 slots of a 32x32 valve frame take
//! about 3.7 GB). Sampled sequences lie inside one episode: a trained span of T transitions
//! plus up to `prefix` frames of context before it, left-padded to a common length.

use std::collections::VecDeque;

use rand::Rng;

pub(crate) const CHUNK_SLOTS: usize = 16_384;

/// Fixed-width records in lazily allocated chunks.
struct Chunked<T: Copy + Default> {
    width: usize,
    chunks: Vec<Vec<T>>,
}

impl<T: Copy + Default> Chunked<T> {
    fn new(width: usize, slots: usize) -> Self {
        Self {
            width,
            chunks: (0..slots.div_ceil(CHUNK_SLOTS))
                .map(|_| Vec::new())
                .collect(),
        }
    }
    fn get(&self, slot: usize) -> &[T] {
        let chunk = &self.chunks[slot / CHUNK_SLOTS];
        let start = (slot % CHUNK_SLOTS) * self.width;
        &chunk[start..start + self.width]
    }
    fn set(&mut self, slot: usize, values: &[T]) {
        debug_assert_eq!(values.len(), self.width);
        let chunk = &mut self.chunks[slot / CHUNK_SLOTS];
        if chunk.is_empty() {
            *chunk = vec![T::default(); CHUNK_SLOTS * self.width];
        }
        let start = (slot % CHUNK_SLOTS) * self.width;
        chunk[start..start + self.width].copy_from_slice(values);
    }
    fn allocated_bytes(&self) -> usize {
        self.chunks
            .iter()
            .map(|c| c.len() * std::mem::size_of::<T>())
            .sum()
    }
}

/// Sizes of one stored frame and transition.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    pub image: usize,
    pub vector: usize,
    pub privileged: usize,
    /// LSTM (h, c) entries (0 for the models without memory).
    pub state: usize,
    pub action: usize,
}

/// One finished episode, as an actor collected it.
#[derive(Clone, Debug, Default)]
pub struct Episode {
    /// n + 1 frames.
    pub images: Vec<u8>,
    pub vector: Vec<f32>,
    pub privileged: Vec<f32>,
    pub states: Vec<f32>,
    /// n transitions: actions in [-1, 1] (the squashed space), rewards, true terminations.
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    pub terminal: Vec<bool>,
}

impl Episode {
    pub fn transitions(&self) -> usize {
        self.rewards.len()
    }
}

struct Stored {
    id: u64,
    first_frame: u64,
    transitions: usize,
}

/// A sampled batch, host side: `sequences` x `length` frames, `sequences` x `steps` transitions.
#[derive(Debug, Default)]
pub struct Sampled {
    pub sequences: usize,
    pub length: usize,
    pub steps: usize,
    pub images: Vec<u8>,
    pub vector: Vec<f32>,
    pub privileged: Vec<f32>,
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    pub terminal: Vec<f32>,
    pub valid: Vec<bool>,
    pub first: Vec<bool>,
    /// The stored LSTM state at each sequence's first valid frame.
    pub initial_state: Vec<f32>,
}

pub struct Replay {
    layout: Layout,
    slots: usize,
    images: Chunked<u8>,
    vector: Chunked<f32>,
    privileged: Chunked<f32>,
    states: Chunked<f32>,
    actions: Chunked<f32>,
    rewards: Chunked<f32>,
    terminal: Chunked<u8>,
    episodes: VecDeque<Stored>,
    next_frame: u64,
    transitions: usize,
    /// Episodes ever pushed: the id the next one gets (ids count from 0).
    next_episode: u64,
}

/// Where `Replay::push` put an episode: its id and the frame it starts at (the ring
/// position before the modulo), which is what `ReplayStore` records.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Placed {
    pub id: u64,
    pub first_frame: u64,
}

impl Replay {
    /// A ring of `slots` frames.
    pub fn new(layout: Layout, slots: usize) -> Self {
        Self {
            layout,
            slots,
            images: Chunked::new(layout.image, slots),
            vector: Chunked::new(layout.vector, slots),
            privileged: Chunked::new(layout.privileged, slots),
            states: Chunked::new(layout.state, slots),
            actions: Chunked::new(layout.action, slots),
            rewards: Chunked::new(1, slots),
            terminal: Chunked::new(1, slots),
            episodes: VecDeque::new(),
            next_frame: 0,
            transitions: 0,
            next_episode: 0,
        }
    }

    /// The id the next pushed episode gets.
    pub fn next_episode(&self) -> u64 {
        self.next_episode
    }

    /// The frame the next pushed episode starts at.
    pub fn next_frame(&self) -> u64 {
        self.next_frame
    }

    /// The id of the oldest episode in the ring (`next_episode` when it is empty).
    pub fn first_live_episode(&self) -> u64 {
        self.episodes.front().map_or(self.next_episode, |e| e.id)
    }

    /// Pushes a stored episode back at its own position (`ReplayStore::restore`): episode
    /// `id` starting at `first_frame`, both at or past where the ring stands.
    pub fn restore_episode(&mut self, id: u64, first_frame: u64, episode: &Episode) {
        assert!(
            id >= self.next_episode && first_frame >= self.next_frame,
            "episodes are restored in the order they were stored"
        );
        self.next_episode = id;
        self.next_frame = first_frame;
        self.push(episode);
    }

    /// Sets where the ring stands after a restore (past any episodes lost on disk).
    pub fn set_position(&mut self, next_episode: u64, next_frame: u64) {
        assert!(next_episode >= self.next_episode && next_frame >= self.next_frame);
        self.next_episode = next_episode;
        self.next_frame = next_frame;
    }

    pub fn transitions(&self) -> usize {
        self.transitions
    }

    pub fn episodes(&self) -> usize {
        self.episodes.len()
    }

    pub fn allocated_bytes(&self) -> usize {
        self.images.allocated_bytes()
            + self.vector.allocated_bytes()
            + self.privileged.allocated_bytes()
            + self.states.allocated_bytes()
            + self.actions.allocated_bytes()
            + self.rewards.allocated_bytes()
            + self.terminal.allocated_bytes()
    }

    /// Stores an episode, evicting the oldest ones it overwrites.
    pub fn push(&mut self, episode: &Episode) -> Placed {
        let n = episode.transitions();
        let frames = n + 1;
        let l = self.layout;
        assert!(
            frames <= self.slots,
            "an episode of {frames} frames exceeds the replay"
        );
        assert_eq!(episode.images.len(), frames * l.image, "image bytes");
        assert_eq!(episode.vector.len(), frames * l.vector, "vector");
        assert_eq!(
            episode.privileged.len(),
            frames * l.privileged,
            "privileged"
        );
        assert_eq!(episode.states.len(), frames * l.state, "states");
        assert_eq!(episode.actions.len(), n * l.action, "actions");
        let end = self.next_frame + frames as u64;
        while let Some(oldest) = self.episodes.front() {
            if oldest.first_frame + self.slots as u64 >= end {
                break;
            }
            self.transitions -= oldest.transitions;
            self.episodes.pop_front();
        }
        for f in 0..frames {
            let slot = ((self.next_frame + f as u64) % self.slots as u64) as usize;
            self.images
                .set(slot, &episode.images[f * l.image..(f + 1) * l.image]);
            self.vector
                .set(slot, &episode.vector[f * l.vector..(f + 1) * l.vector]);
            self.privileged.set(
                slot,
                &episode.privileged[f * l.privileged..(f + 1) * l.privileged],
            );
            self.states
                .set(slot, &episode.states[f * l.state..(f + 1) * l.state]);
            if f < n {
                self.actions
                    .set(slot, &episode.actions[f * l.action..(f + 1) * l.action]);
                self.rewards.set(slot, &[episode.rewards[f]]);
                self.terminal.set(slot, &[episode.terminal[f] as u8]);
            }
        }
        self.episodes.push_back(Stored {
            id: self.next_episode,
            first_frame: self.next_frame,
            transitions: n,
        });
        let placed = Placed {
            id: self.next_episode,
            first_frame: self.next_frame,
        };
        self.next_frame = end;
        self.next_episode += 1;
        self.transitions += n;
        placed
    }

    fn slot(&self, frame: u64) -> usize {
        (frame % self.slots as u64) as usize
    }

    /// Whether `sample(_, steps, _)` can draw a sequence.
    pub fn can_sample(&self, steps: usize) -> bool {
        self.episodes.iter().any(|e| e.transitions >= steps)
    }

    /// `sequences` spans of `steps` transitions, each with up to `prefix` frames before it,
    /// uniformly over all such spans in the replay.
    pub fn sample(
        &self,
        rng: &mut impl Rng,
        sequences: usize,
        steps: usize,
        prefix: usize,
    ) -> Sampled {
        let l = self.layout;
        let length = prefix + steps + 1;
        let starts: Vec<usize> = self
            .episodes
            .iter()
            .map(|e| (e.transitions + 1).saturating_sub(steps))
            .collect();
        let mut cumulative = Vec::with_capacity(starts.len());
        let mut total = 0usize;
        for s in &starts {
            total += s;
            cumulative.push(total);
        }
        assert!(total > 0, "no episode holds {steps} transitions yet");
        let mut out = Sampled {
            sequences,
            length,
            steps,
            images: vec![0; sequences * length * l.image],
            vector: vec![0.0; sequences * length * l.vector],
            privileged: vec![0.0; sequences * length * l.privileged],
            actions: vec![0.0; sequences * steps * l.action],
            rewards: vec![0.0; sequences * steps],
            terminal: vec![0.0; sequences * steps],
            valid: vec![false; sequences * length],
            first: vec![false; sequences * length],
            initial_state: vec![0.0; sequences * l.state],
        };
        for b in 0..sequences {
            let pick = rng.random_range(0..total);
            let e = cumulative.partition_point(|&c| c <= pick);
            let offset = pick - if e == 0 { 0 } else { cumulative[e - 1] };
            let episode = &self.episodes[e];
            let t0 = offset; // first trained transition
            let context = prefix.min(t0);
            let pad = prefix - context;
            let first_frame = episode.first_frame + (t0 - context) as u64;
            out.first[b * length + pad] = true;
            let s = self.slot(first_frame);
            out.initial_state[b * l.state..(b + 1) * l.state].copy_from_slice(self.states.get(s));
            for j in pad..length {
                let slot = self.slot(first_frame + (j - pad) as u64);
                let at = b * length + j;
                out.valid[at] = true;
                out.images[at * l.image..(at + 1) * l.image].copy_from_slice(self.images.get(slot));
                out.vector[at * l.vector..(at + 1) * l.vector]
                    .copy_from_slice(self.vector.get(slot));
                out.privileged[at * l.privileged..(at + 1) * l.privileged]
                    .copy_from_slice(self.privileged.get(slot));
            }
            for k in 0..steps {
                let slot = self.slot(episode.first_frame + (t0 + k) as u64);
                let at = b * steps + k;
                out.actions[at * l.action..(at + 1) * l.action]
                    .copy_from_slice(self.actions.get(slot));
                out.rewards[at] = self.rewards.get(slot)[0];
                out.terminal[at] = self.terminal.get(slot)[0] as f32;
            }
        }
        out
    }
}

/// Random valve-sized episodes for tests and benchmarks: a fixture, not training data.
pub mod fixtures {
    use super::{Episode, Layout, Replay};
    use crate::rng::{normals, uniforms, Rng};

    /// An 80-step episode of random valve-sized data in `layout`.
    pub fn random_episode(layout: Layout, rng: &mut Rng) -> Episode {
        let n = 80;
        let frames = n + 1;
        let mut images = vec![0u8; frames * layout.image];
        rand::RngCore::fill_bytes(rng, &mut images);
        Episode {
            images,
            vector: normals(rng, frames * layout.vector),
            privileged: normals(rng, frames * layout.privileged),
            states: normals(rng, frames * layout.state)
                .iter()
                .map(|v| v * 0.1)
                .collect(),
            actions: uniforms(rng, n * layout.action, -1.0, 1.0),
            rewards: normals(rng, n),
            terminal: vec![false; n],
        }
    }

    pub fn filled_replay(layout: Layout, episodes: usize, rng: &mut Rng) -> Replay {
        let mut replay = Replay::new(layout, 100_000);
        for _ in 0..episodes {
            replay.push(&random_episode(layout, rng));
        }
        replay
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    const LAYOUT: Layout = Layout {
        image: 2,
        vector: 2,
        privileged: 1,
        state: 2,
        action: 1,
    };

    /// An episode whose every entry encodes (episode id, frame index).
    fn episode(id: usize, n: usize) -> Episode {
        let code = |f: usize| (id * 1000 + f) as f32;
        Episode {
            images: (0..=n).flat_map(|f| [id as u8, f as u8]).collect(),
            vector: (0..=n).flat_map(|f| [code(f), 0.0]).collect(),
            privileged: (0..=n).map(code).collect(),
            states: (0..=n).flat_map(|f| [code(f), -code(f)]).collect(),
            actions: (0..n).map(code).collect(),
            rewards: (0..n).map(code).collect(),
            terminal: (0..n).map(|f| f == n - 1 && id.is_multiple_of(2)).collect(),
        }
    }

    #[test]
    fn sequences_never_cross_an_episode_boundary() {
        let mut replay = Replay::new(LAYOUT, 200);
        for id in 0..40 {
            replay.push(&episode(id, 10 + id % 7)); // overflows the ring: evictions
        }
        assert!(replay.episodes() < 40);
        let mut rng = rand::rngs::StdRng::seed_from_u64(0);
        let (steps, prefix) = (4, 3);
        let batch = replay.sample(&mut rng, 500, steps, prefix);
        let length = prefix + steps + 1;
        for b in 0..500 {
            let codes: Vec<f32> = (0..length)
                .filter(|&j| batch.valid[b * length + j])
                .map(|j| batch.vector[(b * length + j) * 2])
                .collect();
            let id = codes[0] as usize / 1000;
            assert!(codes.windows(2).all(|w| w[1] == w[0] + 1.0), "{codes:?}");
            assert!(
                codes.iter().all(|&c| c as usize / 1000 == id),
                "crossed episodes: {codes:?}"
            );
            // Valid frames are the contiguous tail after the padding, marked first once.
            let pad = length - codes.len();
            assert!(batch.first[b * length + pad]);
            assert_eq!(
                batch.first[b * length..(b + 1) * length]
                    .iter()
                    .filter(|&&f| f)
                    .count(),
                1
            );
            assert_eq!(batch.initial_state[b * 2], codes[0]);
            // Transitions are the frames' own, the last `steps` before the final frame.
            let first_trained = codes[codes.len() - steps - 1];
            for k in 0..steps {
                assert_eq!(batch.actions[b * steps + k], first_trained + k as f32);
                assert_eq!(batch.rewards[b * steps + k], first_trained + k as f32);
            }
            // The image bytes are the same frame.
            let last = b * length + length - 1;
            assert_eq!(batch.images[last * 2] as usize, id % 256);
        }
    }

    #[test]
    fn memory_is_allocated_in_chunks_as_it_fills() {
        let mut replay = Replay::new(LAYOUT, 10 * CHUNK_SLOTS);
        assert_eq!(replay.allocated_bytes(), 0);
        replay.push(&episode(0, 10));
        let one = replay.allocated_bytes();
        assert!(one > 0);
        replay.push(&episode(1, 10));
        assert_eq!(replay.allocated_bytes(), one);
        assert_eq!(replay.transitions(), 20);
    }
}
