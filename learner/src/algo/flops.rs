//! Floating-point operations of one SAC update, counted from the layer shapes.
//!
//! Conventions (those of most FLOP counters, e.g. fvcore and DeepSpeed's):
//! - a multiply-accumulate is 2 FLOPs; only convolutions, linear layers and the LSTM's and
//!   attention's products are counted: activations, normalisation, losses and the
//!   optimizers' elementwise work are left out (a few percent here);
//! - a backward pass costs twice its forward (gradients of the inputs and of the
//!   weights), except where no input gradient is needed: the first convolution (its input is
//!   the image) pays only its weight gradient, 1x;
//! - what runs without gradient (the critic target, and the memory models' context frames
//!   when `sac.context_encoder_gradient` is off) costs its forward only;
//! - the actor's loss runs on one update in `sac.actor_every`: its FLOPs are averaged.
//!
//! The update (`Sac::update`) per batch of B sequences x L frames, T trained steps:
//! encoder over the B L frames (forward and backward through the critic loss), the memory
//! over them (the memory models), the twin critics on B T samples (forward, backward),
//! the target (actor and target critics on B T next samples, no gradient; with
//! `sac.target_representation` also the target encoder and memory), and the actor loss
//! (actor and critics on B T samples, forward and backward).

use crate::algo::networks::{feature_width, observation_width, Dims};
use crate::config::Config;

/// FLOPs of a linear layer per sample.
fn linear(input: i64, output: i64) -> f64 {
    2.0 * (input * output) as f64
}

/// FLOPs of an MLP of `layers` hidden layers of `hidden` units, per sample.
fn mlp(input: i64, hidden: i64, layers: usize, output: i64) -> f64 {
    let mut widths = vec![input];
    widths.extend(std::iter::repeat_n(hidden, layers));
    widths.push(output);
    widths.windows(2).map(|w| linear(w[0], w[1])).sum()
}

/// FLOPs of a k x k convolution producing `out_hw` positions of `out_c` channels.
fn conv(in_c: i64, out_c: i64, k: i64, out_hw: [i64; 2]) -> f64 {
    2.0 * (in_c * out_c * k * k * out_hw[0] * out_hw[1]) as f64
}

/// Forward FLOPs per frame of the encoder, split into the first convolution (whose
/// backward is cheaper) and the rest (none without an image).
pub fn encoder_forward(config: &Config, dims: &Dims) -> (f64, f64) {
    let model = &config.model;
    let [c1, c2] = model.conv_channels;
    let Some([h, w, c]) = dims.image else {
        return (0.0, 0.0);
    };
    let first_hw = [(h + 1) / 2, (w + 1) / 2]; // stride 2, padding 1, kernel 3
    let map_hw = [(h + 3) / 4, (w + 3) / 4];
    let first = conv(c, c1, 3, first_hw);
    let mut rest =
        conv(c1, c2, 3, map_hw) + linear(c2 * map_hw[0] * map_hw[1], model.image_feature);
    if model.kind.spatial_attention() {
        rest += conv(c2, 1, 3, map_hw);
    }
    (first, rest)
}

/// Forward FLOPs of the memory per frame (LSTM step, attention score) and per output
/// (the attention-weighted sum over the window).
pub fn memory_forward(config: &Config, dims: &Dims) -> (f64, f64) {
    let model = &config.model;
    if !model.kind.memory() {
        return (0.0, 0.0);
    }
    let (dy, hidden) = (observation_width(model, dims), model.lstm_hidden);
    let lstm = linear(dy, 4 * hidden) + linear(hidden, 4 * hidden);
    let score = linear(hidden, model.attention_hidden) + linear(model.attention_hidden, 1);
    let context = 2.0 * (model.window * hidden) as f64;
    (lstm + score, context)
}

/// The update's FLOPs by part, and in all.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct UpdateFlops {
    pub encoder: f64,
    pub memory: f64,
    pub critics: f64,
    pub targets: f64,
    pub actor: f64,
    pub total: f64,
}

/// The FLOPs of one update of `config`'s model on `dims`-shaped data.
pub fn update(config: &Config, dims: &Dims) -> UpdateFlops {
    let model = &config.model;
    let (sequences, steps) = config.sequence_shape();
    let frames = (sequences * (config.prefix() + steps + 1)) as f64;
    let samples = (sequences * steps) as f64;
    let (first, rest) = encoder_forward(config, dims);
    let (per_frame, per_output) = memory_forward(config, dims);
    // Memory outputs: the T + 1 positions each sequence needs (now and next).
    let outputs = (sequences * (steps + 1)) as f64;
    let memory_forward = frames * per_frame + outputs * per_output;
    let encoder_forward = frames * (first + rest);
    let dz = feature_width(model, dims);
    let critic = 2.0
        * mlp(
            dz + dims.privileged + dims.action,
            model.hidden,
            model.hidden_layers,
            1,
        );
    let actor = mlp(dz, model.hidden, model.hidden_layers, 2 * dims.action);
    let auxiliary = if config.sac.auxiliary_weight > 0.0 && dims.privileged > 0 {
        linear(dz, dims.privileged) * outputs
    } else {
        0.0
    };
    // Frames whose encoding the critic loss differentiates.
    let trained_frames = if config.sac.context_encoder_gradient {
        frames
    } else {
        outputs
    };
    let encoder = encoder_forward + trained_frames * (first + 2.0 * rest);
    let memory = 3.0 * memory_forward;
    let critics = 3.0 * samples * critic + 3.0 * auxiliary;
    let mut targets = samples * (actor + critic);
    if config.sac.target_representation {
        targets += encoder_forward + memory_forward;
    }
    // The actor's loss runs the actor and the critics forward and back.
    let actor_part = 3.0 * samples * (actor + critic) / config.sac.actor_every as f64;
    let total = encoder + memory + critics + targets + actor_part;
    UpdateFlops {
        encoder,
        memory,
        critics,
        targets,
        actor: actor_part,
        total,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::networks::VALVE;
    use crate::config::ModelKind;

    #[test]
    fn layer_counts_match_a_hand_count() {
        // 3x3 stride-2 convolutions on 32x32x3: 16x16x16 = 4096 outputs of 27 MACs, then
        // 8x8x32 = 2048 outputs of 144 MACs; the fc 2048 -> 8.
        let mut config = Config::default();
        config.model.kind = ModelKind::Sac;
        let (first, rest) = encoder_forward(&config, &VALVE);
        assert_eq!(first, 2.0 * 4096.0 * 27.0);
        assert_eq!(rest, 2.0 * 2048.0 * 144.0 + 2.0 * 2048.0 * 8.0);
        config.model.kind = ModelKind::Vision;
        let (_, with_attention) = encoder_forward(&config, &VALVE);
        assert_eq!(with_attention - rest, 2.0 * 64.0 * 32.0 * 9.0);
        assert_eq!(mlp(10, 4, 2, 1), 2.0 * (40.0 + 16.0 + 4.0));
    }

    #[test]
    fn the_memory_models_cost_more_and_the_encoder_dominates_vacm() {
        let cost = |kind| {
            let mut config = Config::default();
            config.model.kind = kind;
            update(&config, &VALVE)
        };
        let (sac, vacm) = (cost(ModelKind::Sac), cost(ModelKind::Vacm));
        assert_eq!(sac.memory, 0.0);
        assert!(vacm.total > sac.total);
        assert!(vacm.encoder > 0.4 * vacm.total, "{vacm:?}");
        // About 2 GFLOP for VACM's update at the defaults.
        assert!((1.0e9..3.0e9).contains(&vacm.total), "{}", vacm.total);
        let parts = vacm.encoder + vacm.memory + vacm.critics + vacm.targets + vacm.actor;
        assert!((parts - vacm.total).abs() < 1.0);
    }

    #[test]
    fn burn_in_and_delayed_actor_updates_count_less() {
        let mut config = Config::default();
        let lean = update(&config, &VALVE);
        config.sac.context_encoder_gradient = true;
        let full = update(&config, &VALVE);
        // Each sequence's 19 context frames lose their backward; the trained ones keep it.
        let (sequences, _) = config.sequence_shape();
        let (first, rest) = encoder_forward(&config, &VALVE);
        let saved = sequences as f64 * 19.0 * (first + 2.0 * rest);
        assert!((full.encoder - lean.encoder - saved).abs() < 1.0);
        config.sac.actor_every = 1;
        assert!((update(&config, &VALVE).actor - 2.0 * full.actor).abs() < 1.0);
        // SAC has no context frames: the option changes nothing there.
        config.model.kind = ModelKind::Sac;
        let sac = update(&config, &VALVE).encoder;
        config.sac.context_encoder_gradient = false;
        assert_eq!(update(&config, &VALVE).encoder, sac);
    }
}
