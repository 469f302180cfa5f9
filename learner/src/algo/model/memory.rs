//! The cognition model: an LSTM over y_t and contextual attention over its last n states,
//! eqs. (1)-(3): e_t = w^T tanh(W s_t + b), alpha = softmax(e) over the window,
//! g = sum_t alpha_t s_t. Actor and critics read [g, s_t].

use tch::nn::{self, Module, RNN};
use tch::{Kind, Tensor};

#[derive(Debug)]
pub struct Memory {
    lstm: nn::LSTM,
    score_hidden: nn::Linear,
    score_out: nn::Linear,
    pub hidden: i64,
    pub window: i64,
}

/// LSTM state (h, c), each (B, hidden).
pub struct State {
    pub h: Tensor,
    pub c: Tensor,
}

impl State {
    pub fn zeros(batch: i64, hidden: i64, device: tch::Device) -> Self {
        Self {
            h: Tensor::zeros([batch, hidden], (Kind::Float, device)),
            c: Tensor::zeros([batch, hidden], (Kind::Float, device)),
        }
    }
}

impl Memory {
    pub fn new(
        path: &nn::Path,
        input: i64,
        hidden: i64,
        window: i64,
        attention_hidden: i64,
    ) -> Self {
        Self {
            lstm: nn::lstm(path / "lstm", input, hidden, Default::default()),
            score_hidden: nn::linear(
                path / "attention" / "w",
                hidden,
                attention_hidden,
                Default::default(),
            ),
            score_out: nn::linear(
                path / "attention" / "v",
                attention_hidden,
                1,
                nn::LinearConfig {
                    bias: false,
                    ..Default::default()
                },
            ),
            hidden,
            window,
        }
    }

    /// One LSTM step: y (B, dy), state -> the new state; s_t is its `h`.
    pub fn step(&self, y: &Tensor, state: &State) -> State {
        let nn::LSTMState((h, c)) = self.lstm.step(
            y,
            &nn::LSTMState((state.h.unsqueeze(0), state.c.unsqueeze(0))),
        );
        State {
            h: h.squeeze_dim(0),
            c: c.squeeze_dim(0),
        }
    }

    /// e for every state: (..., hidden) -> (...).
    pub fn scores(&self, states: &Tensor) -> Tensor {
        self.score_out
            .forward(&self.score_hidden.forward(states).tanh())
            .squeeze_dim(-1)
    }

    /// Contextual attention over windows: `states` (..., W, hidden), `scores` (..., W),
    /// `valid` (..., W) bool (false: padding before the episode began). Returns
    /// (g (..., hidden), alpha (..., W)); padded steps get weight 0.
    pub fn context(&self, states: &Tensor, scores: &Tensor, valid: &Tensor) -> (Tensor, Tensor) {
        let alpha = Self::weights(scores, valid);
        let g = (alpha.unsqueeze(-1) * states).sum_dim_intlist(-2, false, Kind::Float);
        (g, alpha)
    }

    /// alpha = softmax(e) over each window, 0 on padding: `scores`, `valid` (..., W).
    fn weights(scores: &Tensor, valid: &Tensor) -> Tensor {
        scores
            .masked_fill(&valid.logical_not(), f64::NEG_INFINITY)
            .softmax(-1, Kind::Float)
    }

    /// Runs a batch of left-padded sequences and attends over each window ending at the last
    /// `outputs` positions. `y` (B, L, dy); `first` (B, L) marks the first valid position of
    /// each sequence (everything before it is padding), where `initial` (the stored acting
    /// state) is loaded; `valid` (B, L). Returns z = [g, s] (B, outputs, 2 hidden) and alpha
    /// (B, outputs, W).
    ///
    /// The LSTM runs as one fused call over the whole length rather than step by step (8x
    /// faster forward and backward here): each sequence is shifted left so that it starts at
    /// position 0 from its stored state, and its states are shifted back afterwards.
    pub fn unroll(
        &self,
        y: &Tensor,
        first: &Tensor,
        valid: &Tensor,
        initial: &State,
        outputs: i64,
    ) -> (Tensor, Tensor) {
        let (batch, length, dy) = y.size3().expect("y is (B, L, dy)");
        let device = y.device();
        let pad = first.to_kind(Kind::Int64).argmax(1, true); // (B, 1)
        let positions = Tensor::arange(length, (Kind::Int64, device)).unsqueeze(0);
        // Shifted: position p holds frame p + pad (past the end: the last frame, whose
        // states are never read back).
        let forward = (&positions + &pad).clamp_max(length - 1);
        let shifted = y.gather(
            1,
            &forward.unsqueeze(-1).expand([batch, length, dy], false),
            false,
        );
        let (shifted_states, _) = self.lstm.seq_init(
            &shifted,
            &nn::LSTMState((initial.h.unsqueeze(0), initial.c.unsqueeze(0))),
        );
        let hidden = self.hidden;
        let back = (&positions - &pad).clamp_min(0);
        let states = shifted_states.gather(
            1,
            &back.unsqueeze(-1).expand([batch, length, hidden], false),
            false,
        ) * valid.unsqueeze(-1).to_kind(Kind::Float); // (B, L, H); padding: zeros
        let scores = self.scores(&states); // (B, L)
        let w = self.window;
        let start = length - outputs - w + 1;
        assert!(
            start >= 0,
            "sequences need window - 1 steps of context before the outputs"
        );
        let span_length = outputs + w - 1;
        let span = states.narrow(1, start, span_length);
        let score_windows = scores.narrow(1, start, span_length).unfold(1, w, 1);
        let valid_windows = valid.narrow(1, start, span_length).unfold(1, w, 1);
        // alpha: (B, outputs, W).
        let alpha = Self::weights(&score_windows, &valid_windows);
        // g for every output as one banded matmul: row o of the (outputs, span) matrix holds
        // output o's W weights at columns o..o + W, so g = A @ span. This is the windows'
        // weighted sum without materialising the (B, outputs, W, H) windows and their
        // gradient (~25% faster forward and backward here).
        let columns = (Tensor::arange(outputs, (Kind::Int64, device)).unsqueeze(1)
            + Tensor::arange(w, (Kind::Int64, device)).unsqueeze(0))
        .unsqueeze(0)
        .expand([batch, outputs, w], false);
        let banded = Tensor::zeros([batch, outputs, span_length], (Kind::Float, device))
            .scatter(2, &columns, &alpha);
        let g = banded.bmm(&span);
        let current = states.narrow(1, length - outputs, outputs);
        (Tensor::cat(&[g, current], -1), alpha)
    }
}

/// The acting side's memory of one batch of envs: LSTM state and the last W states.
pub struct Window {
    pub state: State,
    /// (K, W, H), oldest first.
    pub states: Tensor,
    /// (K, W) bool.
    pub valid: Tensor,
}

impl Window {
    pub fn new(envs: i64, memory: &Memory, device: tch::Device) -> Self {
        Self::with_sizes(envs, memory.hidden, memory.window, device)
    }

    pub fn with_sizes(envs: i64, hidden: i64, window: i64, device: tch::Device) -> Self {
        Self {
            state: State::zeros(envs, hidden, device),
            states: Tensor::zeros([envs, window, hidden], (Kind::Float, device)),
            valid: Tensor::zeros([envs, window], (Kind::Bool, device)),
        }
    }

    /// `copies` detached copies of env `i`'s memory, as a window of `copies` envs (to run
    /// variations of one observation from the same past).
    pub fn repeat(&self, i: i64, copies: i64) -> Window {
        let rows = |t: &Tensor| {
            let row = t.get(i).detach().unsqueeze(0);
            let mut reps = vec![1i64; row.dim()];
            reps[0] = copies;
            row.repeat(reps.as_slice())
        };
        Window {
            state: State {
                h: rows(&self.state.h),
                c: rows(&self.state.c),
            },
            states: rows(&self.states),
            valid: rows(&self.valid),
        }
    }

    /// Forgets env `i`'s past (a new episode).
    pub fn clear(&mut self, i: i64) {
        let _ = self.state.h.get(i).zero_();
        let _ = self.state.c.get(i).zero_();
        let _ = self.states.get(i).zero_();
        let _ = self.valid.get(i).zero_();
    }

    /// Advances every env by one observation feature y (K, dy); returns z = [g, s] (K, 2H)
    /// and the contextual attention weights alpha over the window (K, W), oldest first.
    pub fn advance(&mut self, memory: &Memory, y: &Tensor) -> (Tensor, Tensor) {
        self.state = memory.step(y, &self.state);
        let s = &self.state.h;
        self.states = Tensor::cat(
            &[self.states.narrow(1, 1, memory.window - 1), s.unsqueeze(1)],
            1,
        );
        let ones = Tensor::ones([s.size()[0], 1], (Kind::Bool, s.device()));
        self.valid = Tensor::cat(&[self.valid.narrow(1, 1, memory.window - 1), ones], 1);
        let scores = memory.scores(&self.states);
        let (g, alpha) = memory.context(&self.states, &scores, &self.valid);
        (Tensor::cat(&[g, s.shallow_clone()], -1), alpha)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    fn memory(vs: &nn::VarStore) -> Memory {
        Memory::new(&(vs.root() / "memory"), 17, 16, 5, 8)
    }

    #[test]
    fn attention_sums_to_one_and_ignores_padding() {
        let vs = nn::VarStore::new(Device::Cpu);
        let m = memory(&vs);
        let states = Tensor::randn([3, 5, 16], (Kind::Float, Device::Cpu));
        let scores = m.scores(&states);
        let valid = Tensor::from_slice(&[1u8, 1, 1, 1, 1, 0, 0, 1, 1, 1, 0, 0, 0, 0, 1])
            .to_kind(Kind::Bool)
            .view([3, 5]);
        let (g, alpha) = m.context(&states, &scores, &valid);
        assert_eq!(g.size(), [3, 16]);
        let sums = alpha.sum_dim_intlist(-1, false, Kind::Float);
        assert!((sums - 1.0).abs().max().double_value(&[]) < 1e-5);
        let padded = alpha.masked_select(&valid.logical_not());
        assert_eq!(padded.abs().sum(Kind::Float).double_value(&[]), 0.0);
        // Changing a padded state changes nothing.
        let changed = states.copy();
        let _ = changed.get(1).get(0).fill_(100.0);
        let (g2, _) = m.context(&changed, &m.scores(&changed), &valid);
        assert!((g2.get(1) - g.get(1)).abs().max().double_value(&[]) < 1e-6);
        // The last row attends to its only valid step: g is that state.
        assert!(
            (g.get(2) - states.get(2).get(4))
                .abs()
                .max()
                .double_value(&[])
                < 1e-6
        );
    }

    #[test]
    fn unroll_matches_step_by_step_acting() {
        let vs = nn::VarStore::new(Device::Cpu);
        let m = memory(&vs);
        let (length, pads) = (11, [2i64, 0, 5]);
        // Acting: from a zero state, step by step, each sequence's own valid frames.
        let y = Tensor::randn([3, length, 17], (Kind::Float, Device::Cpu));
        let valid = Tensor::arange(length, (Kind::Int64, Device::Cpu))
            .unsqueeze(0)
            .ge_tensor(&Tensor::from_slice(&pads).unsqueeze(1));
        let first = Tensor::arange(length, (Kind::Int64, Device::Cpu))
            .unsqueeze(0)
            .eq_tensor(&Tensor::from_slice(&pads).unsqueeze(1));
        // Padding holds garbage, which must not matter.
        let padded = y.where_self(&valid.unsqueeze(-1), &(y.ones_like() * 1e3));
        let initial = State::zeros(3, 16, Device::Cpu);
        let outputs = length - 4; // window 5 needs 4 steps before the first output
        let (z, alpha) = m.unroll(&padded, &first, &valid, &initial, outputs);
        assert_eq!(z.size(), [3, outputs, 32]);
        assert_eq!(alpha.size(), [3, outputs, 5]);
        for (b, pad) in pads.iter().enumerate() {
            let b = b as i64;
            let mut window = Window::new(1, &m, Device::Cpu);
            for t in *pad..length {
                let (acted, weights) = window.advance(&m, &y.get(b).narrow(0, t, 1));
                let j = t - (length - outputs);
                if j >= 0 {
                    let diff = (z.get(b).get(j) - acted.get(0))
                        .abs()
                        .max()
                        .double_value(&[]);
                    assert!(diff < 1e-5, "sequence {b} position {t}: {diff}");
                    // The attention acting computes is the one training unrolls.
                    let diff = (alpha.get(b).get(j) - weights.get(0))
                        .abs()
                        .max()
                        .double_value(&[]);
                    assert!(diff < 1e-5, "weights of {b} at {t}: {diff}");
                }
            }
        }
    }
}
