//! The SAC update: twin critics with Polyak-averaged targets, automatic entropy tuning, a
//! tanh-squashed Gaussian actor on detached features. A time-limit end is not terminal:
//! only true terminations cut the bootstrap.

use tch::nn::{Module, VarStore};
use tch::{Device, Kind, Tensor};

use crate::algo::adam::{Adam, NamedTensors};
use crate::algo::model::critic::TwinCritic;
use crate::algo::networks::{build_critic, Dims, Networks};
use crate::algo::replay::Sampled;
use crate::config::{Config, SacConfig};
use crate::error::Result;

/// target <- tau * online + (1 - tau) * target, matched by variable name.
pub fn polyak(target: &VarStore, online: &VarStore, tau: f64) {
    let online = online.variables();
    tch::no_grad(|| {
        for (name, mut t) in target.variables() {
            let o = &online[&name];
            let _ = t.g_mul_scalar_(1.0 - tau).g_add_(&(o * tau));
        }
    });
}

/// Critic targets over a span of `t` consecutive transitions ([b, t] each): for step i,
/// sum_{k<m} gamma^k r_{i+k} + gamma^m V(s_{i+m}) with m = min(n, t - i), where
/// `next_value[:, j]` is V(s_{j+1}); a true termination stops both the sum and the bootstrap.
pub fn n_step_targets(
    rewards: &Tensor,
    terminal: &Tensor,
    next_value: &Tensor,
    gamma: f64,
    n: usize,
) -> Tensor {
    let t = rewards.size()[1];
    let n = (n as i64).clamp(1, t);
    // Shift a [b, t] tensor left by k steps, zero-filled at the end.
    let ahead = |x: &Tensor, k: i64| {
        if k == 0 {
            x.shallow_clone()
        } else {
            x.narrow(1, k, t - k).pad([0, k], "constant", Some(0.0))
        }
    };
    let step = Tensor::arange(t, (Kind::Float, rewards.device()));
    let mut total = rewards.zeros_like();
    let mut discount = rewards.ones_like();
    for k in 0..n {
        let inside = step.lt(t - k).to_kind(Kind::Float);
        total += &discount * ahead(rewards, k) * &inside;
        discount = &discount * (1.0 - ahead(terminal, k)) * gamma;
        // The bootstrap of step i comes after its last summed reward, k = m_i - 1.
        let last = if k == n - 1 {
            inside
        } else {
            step.eq(t - 1 - k).to_kind(Kind::Float)
        };
        total += &discount * ahead(next_value, k) * last;
    }
    total
}

impl Target {
    fn store(&self) -> &VarStore {
        match self {
            Target::Heads { store, .. } => store,
            Target::Representation(nets) => &nets.representation,
        }
    }
}

/// One update's numbers (the metric names of metrics.jsonl).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct UpdateStats {
    pub critic_loss: f64,
    pub actor_loss: f64,
    pub alpha: f64,
    pub alpha_loss: f64,
    pub q_mean: f64,
    pub entropy: f64,
    pub critic_grad_norm: f64,
    /// Mean squared error of the auxiliary head (0 without it).
    pub auxiliary_loss: f64,
    /// The share of `actor_lr` and `critic_lr` the update used (`sac.lr_anneal_start`).
    pub lr_scale: f64,
}

/// The Polyak-averaged target networks.
enum Target {
    /// Only the critic heads, over the online features.
    Heads { store: VarStore, critic: TwinCritic },
    /// Encoder, memory and critic heads (`sac.target_representation`).
    Representation(Box<Networks>),
}

pub struct Sac {
    pub nets: Networks,
    target: Target,
    pub alpha_store: VarStore,
    log_alpha: Tensor,
    pub critic_optimizer: Adam,
    pub actor_optimizer: Adam,
    pub alpha_optimizer: Adam,
    config: SacConfig,
    pub log_scale: f64,
    target_entropy: f64,
    pub updates: u64,
    /// The updates at which the networks were reset (`sac.reset_every`), checkpointed.
    pub resets: Vec<u64>,
    /// The last actor update's (actor loss, alpha loss, entropy), reported by the critic
    /// updates in between (`sac.actor_every`).
    last_actor: (f64, f64, f64),
    /// The running average of the online networks (`sac.policy_average`), checkpointed.
    pub average: Option<Networks>,
    /// The share of the configured actor and critic learning rates in use (`set_lr_scale`).
    lr_scale: f64,
}

impl Sac {
    /// `action_low`/`high`: the env's bounds (for the log-probability's Jacobian).
    pub fn new(
        config: &Config,
        dims: &Dims,
        action_low: &[f32],
        action_high: &[f32],
        device: Device,
    ) -> Self {
        let nets = Networks::new(config, dims, device);
        let target = if config.sac.target_representation {
            Target::Representation(Box::new(Networks::new(config, dims, device)))
        } else {
            let store = VarStore::new(device);
            let critic = build_critic(
                &(store.root() / "critic"),
                &config.model,
                dims,
                nets.precision,
            );
            Target::Heads { store, critic }
        };
        tch::no_grad(|| {
            let online = nets.representation.variables();
            for (name, mut t) in target.store().variables() {
                t.copy_(&online[&name]);
            }
        });
        let average = (config.sac.policy_average > 0.0).then(|| {
            let mut average = Networks::new(config, dims, device);
            copy_networks(&mut average, &nets);
            average
        });
        let alpha_store = VarStore::new(device);
        let log_alpha = alpha_store.root().var(
            "log_alpha",
            &[1],
            tch::nn::Init::Const(config.sac.init_alpha.ln()),
        );
        let log_scale = action_low
            .iter()
            .zip(action_high)
            .map(|(l, h)| ((h - l) as f64 / 2.0).ln())
            .sum();
        Self {
            critic_optimizer: Adam::of_store(&nets.representation, config.sac.critic_lr),
            actor_optimizer: Adam::of_store(&nets.actor_store, config.sac.actor_lr),
            alpha_optimizer: Adam::of_store(&alpha_store, config.sac.alpha_lr),
            nets,
            target,
            alpha_store,
            log_alpha,
            config: config.sac,
            log_scale,
            target_entropy: config.sac.target_entropy_per_dim * dims.action as f64,
            updates: 0,
            resets: vec![],
            last_actor: (0.0, 0.0, 0.0),
            average,
            lr_scale: 1.0,
        }
    }

    /// The target networks' variables, named as their online counterparts.
    pub fn target_store(&self) -> &VarStore {
        self.target.store()
    }

    /// Sets the actor's and the critic's learning rates to `scale` of the configured ones
    /// (`Config::lr_scale`); the temperature's stays.
    pub fn set_lr_scale(&mut self, scale: f64) {
        self.critic_optimizer.lr = self.config.critic_lr * scale;
        self.actor_optimizer.lr = self.config.actor_lr * scale;
        self.lr_scale = scale;
    }

    /// The temperature the losses use: the learned one, never below `sac.alpha_floor`.
    pub fn alpha(&self) -> f64 {
        self.log_alpha
            .exp()
            .double_value(&[0])
            .max(self.config.alpha_floor)
    }

    pub fn update(&mut self, batch: &Sampled) -> UpdateStats {
        self.update_with_noise(batch, None)
    }

    /// The update with the policy's reparameterisation noise given, (B, T, du) each for the
    /// target's next actions and the actor's loss (None: drawn from torch's generator).
    pub fn update_with_noise(
        &mut self,
        batch: &Sampled,
        noise: Option<[&Tensor; 2]>,
    ) -> UpdateStats {
        let sac = self.config;
        let reset_due = sac.reset_every > 0
            && self.updates > 0
            && self.updates.is_multiple_of(sac.reset_every)
            && self.resets.last() != Some(&self.updates);
        if reset_due {
            // A reset failing (a copy between stores of the same shapes) is a bug, not data.
            self.reset_networks(sac.reset_representation)
                .expect("resetting networks of identical shapes");
            self.resets.push(self.updates);
        }
        let device = self.nets.device();
        let (b, t) = (batch.sequences as i64, batch.steps as i64);
        let du = self.nets.dims.action;
        let features = self.nets.sequence_features(batch);
        let (z, critic_input) = (&features.z, &features.critic_input);
        let z_now = z.narrow(1, 0, t);
        let critic_now = critic_input.narrow(1, 0, t);
        let actions = Tensor::from_slice(&batch.actions)
            .view([b, t, du])
            .to_device(device);
        let rewards = Tensor::from_slice(&batch.rewards)
            .view([b, t])
            .to_device(device)
            * sac.reward_scale;
        let terminal = Tensor::from_slice(&batch.terminal)
            .view([b, t])
            .to_device(device);
        let alpha = self.log_alpha.exp().detach().clamp_min(sac.alpha_floor);

        let target = tch::no_grad(|| {
            // The next action comes from the online actor on online features, as in DrQ;
            // only its value is the target's.
            let z_next = z.narrow(1, 1, t).detach();
            let next = match noise {
                Some([eps, _]) => self.nets.actor.sample_with(&z_next, eps, self.log_scale),
                None => self.nets.actor.sample(&z_next, self.log_scale),
            };
            let (q1, q2) = match &self.target {
                Target::Heads { critic, .. } => {
                    critic.forward(&critic_input.narrow(1, 1, t).detach(), &next.squashed)
                }
                Target::Representation(target) => {
                    let target_input = target.sequence_features(batch).critic_input.narrow(1, 1, t);
                    target.critic.forward(&target_input, &next.squashed)
                }
            };
            let value = q1.minimum(&q2) - &alpha * &next.log_prob;
            n_step_targets(&rewards, &terminal, &value, sac.gamma, sac.n_step)
        });
        let (q1, q2) = self.nets.critic.forward(&critic_now, &actions);
        let critic_loss =
            (&q1 - &target).square().mean(Kind::Float) + (&q2 - &target).square().mean(Kind::Float);
        let auxiliary_loss = match (&self.nets.auxiliary, &features.privileged) {
            (Some(head), Some(privileged)) => {
                Some((head.forward(z) - privileged).square().mean(Kind::Float))
            }
            _ => None,
        };
        let representation_loss = match &auxiliary_loss {
            Some(aux) => &critic_loss + aux * sac.auxiliary_weight,
            None => critic_loss.shallow_clone(),
        };
        self.critic_optimizer.zero_grad();
        representation_loss.backward();
        let critic_grad_norm = self.critic_optimizer.clip(sac.grad_clip);
        self.critic_optimizer.step();

        if self.updates.is_multiple_of(sac.actor_every) {
            let eps = noise.map(|[_, eps]| eps);
            self.last_actor = self.update_actor(&z_now.detach(), &critic_now.detach(), &alpha, eps);
        }
        let (actor_loss, alpha_loss, entropy) = self.last_actor;

        polyak(self.target.store(), &self.nets.representation, sac.tau);
        if let Some(average) = &self.average {
            polyak(
                &average.representation,
                &self.nets.representation,
                sac.policy_average,
            );
            polyak(
                &average.actor_store,
                &self.nets.actor_store,
                sac.policy_average,
            );
        }
        self.updates += 1;
        UpdateStats {
            critic_loss: critic_loss.double_value(&[]),
            actor_loss,
            alpha: self.alpha(),
            alpha_loss,
            q_mean: q1.mean(Kind::Float).double_value(&[]),
            entropy,
            critic_grad_norm,
            auxiliary_loss: auxiliary_loss.map_or(0.0, |a| a.double_value(&[])),
            lr_scale: self.lr_scale,
        }
    }

    /// The actor's and the entropy coefficient's step on detached features; returns (actor
    /// loss, alpha loss, entropy).
    fn update_actor(
        &mut self,
        z: &Tensor,
        critic_input: &Tensor,
        alpha: &Tensor,
        eps: Option<&Tensor>,
    ) -> (f64, f64, f64) {
        let grad_clip = self.config.grad_clip;
        let sample = match eps {
            Some(eps) => self.nets.actor.sample_with(z, eps, self.log_scale),
            None => self.nets.actor.sample(z, self.log_scale),
        };
        let (p1, p2) = self.nets.critic.forward(critic_input, &sample.squashed);
        let actor_loss = (alpha * &sample.log_prob - p1.minimum(&p2)).mean(Kind::Float);
        self.actor_optimizer.zero_grad();
        actor_loss.backward();
        self.actor_optimizer.clip(grad_clip);
        self.actor_optimizer.step();

        let log_prob = sample.log_prob.detach();
        let alpha_loss = -(&self.log_alpha * (&log_prob + self.target_entropy)).mean(Kind::Float);
        self.alpha_optimizer.zero_grad();
        alpha_loss.backward();
        self.alpha_optimizer.step();
        (
            actor_loss.double_value(&[]),
            alpha_loss.double_value(&[]),
            -log_prob.mean(Kind::Float).double_value(&[]),
        )
    }

    /// Re-initialises the actor and the critic heads (and with `representation` the
    /// encoder, memory and auxiliary head), forgets their optimiser moments and copies the
    /// fresh critic into the targets (`sac.reset_every`). The temperature and the replay
    /// stay. Draws the fresh weights from torch's generator.
    pub fn reset_networks(&mut self, representation: bool) -> Result<()> {
        let config = Config {
            model: self.nets.model.clone(),
            sac: self.config,
            run: crate::config::RunConfig {
                precision: self.nets.precision,
                ..Default::default()
            },
        };
        let fresh = Networks::new(&config, &self.nets.dims, self.nets.device());
        let reset = |name: &str| representation || name.starts_with("critic.");
        tch::no_grad(|| -> Result<()> {
            let fresh_vars = fresh.representation.variables();
            for (name, mut t) in self.nets.representation.variables() {
                if reset(&name) {
                    t.copy_(&fresh_vars[&name]);
                }
            }
            self.nets.actor_store.copy(&fresh.actor_store)?;
            // The targets restart from the fresh online weights they average.
            let online = self.nets.representation.variables();
            for (name, mut t) in self.target.store().variables() {
                if reset(&name) {
                    t.copy_(&online[&name]);
                }
            }
            Ok(())
        })?;
        self.critic_optimizer.reset(reset);
        self.actor_optimizer.reset(|_| true);
        Ok(())
    }

    /// Everything a checkpoint needs, by stable name.
    pub fn state_tensors(&self) -> Vec<(String, Tensor)> {
        let mut out: Vec<(String, Tensor)> = self
            .nets
            .named_variables()
            .into_iter()
            .map(|(n, t)| (format!("online.{n}"), t))
            .collect();
        out.extend(
            self.target
                .store()
                .variables()
                .into_iter()
                .map(|(n, t)| (format!("target.{n}"), t)),
        );
        if let Some(average) = &self.average {
            out.extend(
                average
                    .named_variables()
                    .into_iter()
                    .map(|(n, t)| (format!("average.{n}"), t)),
            );
        }
        out.push(("alpha.log_alpha".into(), self.log_alpha.shallow_clone()));
        out.extend(self.critic_optimizer.state("optim.critic"));
        out.extend(self.actor_optimizer.state("optim.actor"));
        out.extend(self.alpha_optimizer.state("optim.alpha"));
        out.sort_by(|a, b| a.0.cmp(&b.0));
        out
    }

    pub fn load_state_tensors(&mut self, saved: Vec<(String, Tensor)>) -> Result<()> {
        let saved = NamedTensors(saved.into_iter().collect());
        self.nets.load_variables(&saved.0, "online.")?;
        tch::no_grad(|| -> Result<()> {
            for (name, mut t) in self.target.store().variables() {
                t.copy_(saved.get(&format!("target.{name}"))?);
            }
            self.log_alpha.copy_(saved.get("alpha.log_alpha")?);
            Ok(())
        })?;
        if let Some(average) = &mut self.average {
            // A checkpoint from before the average was turned on starts it at the online
            // weights.
            if saved.0.keys().any(|k| k.starts_with("average.")) {
                average.load_variables(&saved.0, "average.")?;
            } else {
                copy_networks(average, &self.nets);
            }
        }
        self.critic_optimizer.load_state("optim.critic", &saved)?;
        self.actor_optimizer.load_state("optim.actor", &saved)?;
        self.alpha_optimizer.load_state("optim.alpha", &saved)
    }
}

/// Sets every variable of `to` to `from`'s (networks of one config).
fn copy_networks(to: &mut Networks, from: &Networks) {
    // A copy between stores of the same shapes failing is a bug, not data.
    to.representation
        .copy(&from.representation)
        .and_then(|()| to.actor_store.copy(&from.actor_store))
        .expect("copying networks of identical shapes");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn n_step_targets_match_a_hand_computation() {
        let gamma = 0.5;
        let r = Tensor::from_slice(&[1.0f32, 2.0, 3.0, 4.0, 1.0, 1.0, 1.0, 1.0]).view([2, 4]);
        let v = Tensor::from_slice(&[10.0f32, 20.0, 30.0, 40.0, 8.0, 8.0, 8.0, 8.0]).view([2, 4]);
        // The second row's third transition is a true termination.
        let done = Tensor::from_slice(&[0.0f32, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]).view([2, 4]);
        let got = n_step_targets(&r, &done, &v, gamma, 3);
        let got: Vec<f32> = got.view([-1]).try_into().unwrap();
        let g = gamma as f32;
        let want = [
            1.0 + g * 2.0 + g * g * 3.0 + g * g * g * 30.0,
            2.0 + g * 3.0 + g * g * 4.0 + g * g * g * 40.0,
            3.0 + g * 4.0 + g * g * 40.0,
            4.0 + g * 40.0,
            // The sums stop at the termination and do not bootstrap.
            1.0 + g + g * g,
            1.0 + g,
            1.0,
            1.0 + g * 8.0,
        ];
        for (a, b) in got.iter().zip(want) {
            assert!((a - b).abs() < 1e-5, "{got:?} vs {want:?}");
        }
        // n = 1 is SAC's own target.
        let one = n_step_targets(&r, &done, &v, gamma, 1);
        let own = &r + (1.0 - &done) * gamma * &v;
        assert!(one.allclose(&own, 1e-6, 1e-6, false));
    }

    #[test]
    fn polyak_moves_targets_by_tau() {
        let online = VarStore::new(Device::Cpu);
        let target = VarStore::new(Device::Cpu);
        let o = online.root().var("w", &[3], tch::nn::Init::Const(1.0));
        let t = target.root().var("w", &[3], tch::nn::Init::Const(0.0));
        polyak(&target, &online, 0.25);
        assert!((t.mean(Kind::Float).double_value(&[]) - 0.25).abs() < 1e-6);
        polyak(&target, &online, 0.25);
        assert!((t.mean(Kind::Float).double_value(&[]) - 0.4375).abs() < 1e-6);
        assert!((o.mean(Kind::Float).double_value(&[]) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn the_policy_average_follows_the_updates_and_survives_a_checkpoint() {
        use crate::algo::networks::VALVE as dims;
        let mut config = Config::default();
        config.model.kind = crate::config::ModelKind::Sac;
        config.sac.batch = 32;
        config.sac.actor_every = 1;
        config.sac.policy_average = 0.25;
        tch::manual_seed(3);
        let mut sac = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
        let vars = |nets: &Networks| -> std::collections::HashMap<String, Tensor> {
            nets.named_variables()
                .into_iter()
                .map(|(n, t)| (n, t.detach().copy()))
                .collect()
        };
        let before = vars(&sac.nets);
        assert_eq!(vars(sac.average.as_ref().unwrap()).len(), before.len());
        let mut rng = crate::rng::stream(5, crate::rng::Purpose::Learner, 0);
        let replay =
            crate::algo::replay::fixtures::filled_replay(sac.nets.replay_layout(), 2, &mut rng);
        sac.update(&replay.sample(&mut rng, 8, 4, 0));
        let after = vars(&sac.nets);
        let average = vars(sac.average.as_ref().unwrap());
        let mut moved = 0;
        for (name, avg) in &average {
            // One step from the initial weights: 0.75 w_0 + 0.25 w_1.
            let expected = &before[name] * 0.75 + &after[name] * 0.25;
            let gap = (avg - expected).abs().max().double_value(&[]);
            assert!(gap < 1e-6, "{name}: {gap}");
            if (&after[name] - &before[name]).abs().max().double_value(&[]) > 0.0 {
                moved += 1;
            }
        }
        assert!(moved > 0, "the update moved no weight");
        // A checkpoint round trip restores the average, not the online weights.
        let saved = sac.state_tensors();
        assert!(saved.iter().any(|(n, _)| n.starts_with("average.actor")));
        let mut loaded = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
        loaded
            .load_state_tensors(saved.iter().map(|(n, t)| (n.clone(), t.copy())).collect())
            .unwrap();
        for (name, t) in vars(loaded.average.as_ref().unwrap()) {
            assert_eq!((&t - &average[&name]).abs().max().double_value(&[]), 0.0);
        }
        // One written before the average was on starts it at the online weights.
        let older = saved
            .into_iter()
            .filter(|(n, _)| !n.starts_with("average."));
        loaded.load_state_tensors(older.collect()).unwrap();
        for (name, t) in vars(loaded.average.as_ref().unwrap()) {
            assert_eq!((&t - &after[&name]).abs().max().double_value(&[]), 0.0);
        }
        config.sac.policy_average = 0.0;
        assert!(Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu)
            .average
            .is_none());
    }

    #[test]
    fn an_annealed_update_steps_the_actor_and_critic_by_the_scale_and_the_temperature_not() {
        use crate::algo::networks::VALVE as dims;
        let mut config = Config::default();
        config.model.kind = crate::config::ModelKind::Sac;
        config.sac.batch = 32;
        config.sac.actor_every = 1;
        let snapshot = |sac: &Sac| -> Vec<(String, Tensor)> {
            let mut vars: Vec<(String, Tensor)> = sac
                .nets
                .named_variables()
                .into_iter()
                .chain(sac.alpha_store.variables())
                .map(|(n, t)| (n, t.detach().copy()))
                .collect();
            vars.sort_by(|a, b| a.0.cmp(&b.0));
            vars
        };
        // One Adam step from fresh moments moves each weight by about lr * sign(gradient),
        // so a run at scale s steps s times as far as one at full rate.
        let step_of = |scale: f64| {
            tch::manual_seed(11);
            let mut sac = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
            let mut rng = crate::rng::stream(5, crate::rng::Purpose::Learner, 0);
            let replay =
                crate::algo::replay::fixtures::filled_replay(sac.nets.replay_layout(), 2, &mut rng);
            let batch = replay.sample(&mut rng, 8, 4, 0);
            let before = snapshot(&sac);
            sac.set_lr_scale(scale);
            tch::manual_seed(12);
            let stats = sac.update(&batch);
            assert_eq!(stats.lr_scale, scale);
            let after = snapshot(&sac);
            before
                .into_iter()
                .zip(after)
                .map(|((name, b), (_, a))| (name, (a - b).abs().max().double_value(&[])))
                .collect::<Vec<_>>()
        };
        let full = step_of(1.0);
        let half = step_of(0.5);
        let mut compared = 0;
        for ((name, full), (_, half)) in full.iter().zip(&half) {
            if name == "log_alpha" {
                assert!((half - full).abs() < 1e-9, "the temperature's rate stays");
            } else if *full > 1e-5 {
                let ratio = half / full;
                assert!((ratio - 0.5).abs() < 0.02, "{name}: {ratio}");
                compared += 1;
            }
        }
        assert!(compared > 4, "too few weights moved: {compared}");
    }

    #[test]
    fn the_temperature_never_goes_below_its_floor() {
        use crate::algo::networks::VALVE as dims;
        let mut config = Config::default();
        config.model.kind = crate::config::ModelKind::Sac;
        config.sac.batch = 32;
        config.sac.init_alpha = 0.01;
        config.sac.alpha_floor = 0.2;
        let mut sac = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
        assert_eq!(sac.alpha(), 0.2);
        let mut rng = crate::rng::stream(5, crate::rng::Purpose::Learner, 0);
        let replay =
            crate::algo::replay::fixtures::filled_replay(sac.nets.replay_layout(), 2, &mut rng);
        let batch = replay.sample(&mut rng, 8, 4, 0);
        assert_eq!(sac.update(&batch).alpha, 0.2);
        config.sac.alpha_floor = -1.0;
        assert!(config
            .validate()
            .unwrap_err()
            .to_string()
            .contains("alpha_floor"));
    }

    #[test]
    fn a_reset_renews_the_heads_keeps_the_encoder_and_resyncs_the_targets() {
        use crate::algo::networks::VALVE as dims;
        use crate::config::ModelKind;
        let mut config = Config::default();
        config.model.kind = ModelKind::Sac;
        config.sac.batch = 32;
        config.sac.actor_every = 1;
        config.sac.reset_every = 3;
        let mut sac = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
        let mut rng = crate::rng::stream(4, crate::rng::Purpose::Learner, 0);
        let replay =
            crate::algo::replay::fixtures::filled_replay(sac.nets.replay_layout(), 2, &mut rng);
        let batch = replay.sample(&mut rng, 8, 4, 0);
        for _ in 0..3 {
            sac.update(&batch);
        }
        assert!(
            sac.resets.is_empty(),
            "the reset comes before the 4th update"
        );
        let snapshot = |store: &VarStore| -> std::collections::HashMap<String, Tensor> {
            store
                .variables()
                .into_iter()
                .map(|(n, t)| (n, t.detach().copy()))
                .collect()
        };
        let before = snapshot(&sac.nets.representation);
        let actor_before = snapshot(&sac.nets.actor_store);
        sac.reset_networks(false).unwrap();
        let differs = |a: &Tensor, b: &Tensor| (a - b).abs().max().double_value(&[]) > 0.0;
        for (name, t) in sac.nets.representation.variables() {
            let changed = differs(&t, &before[&name]);
            assert_eq!(changed, name.starts_with("critic."), "{name}");
        }
        assert!(sac
            .nets
            .actor_store
            .variables()
            .iter()
            .all(|(n, t)| differs(t, &actor_before[n])));
        let online = sac.nets.representation.variables();
        for (name, t) in sac.target_store().variables() {
            assert!(!differs(&t, &online[&name]), "{name}: target not re-synced");
        }
        assert_eq!(sac.actor_optimizer.steps, 0);
        // Through the schedule: the 4th update resets once, and a 5th does not again.
        let mut scheduled = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
        for _ in 0..5 {
            scheduled.update(&batch);
        }
        assert_eq!(scheduled.resets, [3]);
    }

    #[test]
    fn auxiliary_head_trains_on_the_privileged_state() {
        use crate::algo::networks::VALVE as dims;
        use crate::config::ModelKind;
        let mut config = Config::default();
        config.model.kind = ModelKind::Sac;
        config.sac.batch = 32;
        config.sac.critic_lr = 1e-2;
        let mut sac = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
        let mut rng = crate::rng::stream(3, crate::rng::Purpose::Learner, 0);
        let replay =
            crate::algo::replay::fixtures::filled_replay(sac.nets.replay_layout(), 2, &mut rng);
        let batch = replay.sample(&mut rng, 8, 4, 0);
        assert!(sac.nets.auxiliary.is_some());
        let first = sac.update(&batch).auxiliary_loss;
        let last = (0..40)
            .map(|_| sac.update(&batch).auxiliary_loss)
            .last()
            .unwrap();
        assert!(first > 0.0 && last < 0.7 * first, "{first} -> {last}");
        // Off: no head, no loss, and no checkpoint key.
        config.sac.auxiliary_weight = 0.0;
        let mut off = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
        assert!(off.nets.auxiliary.is_none());
        assert_eq!(off.update(&batch).auxiliary_loss, 0.0);
        assert!(!off
            .state_tensors()
            .iter()
            .any(|(k, _)| k.contains("auxiliary")));
        assert!(sac
            .state_tensors()
            .iter()
            .any(|(k, _)| k.contains("auxiliary")));
    }

    #[test]
    fn a_target_representation_is_polyak_averaged_and_checkpointed() {
        use crate::algo::networks::VALVE as dims;
        use crate::config::ModelKind;
        let mut config = Config::default();
        config.model.kind = ModelKind::Vacm;
        config.sac.target_representation = true;
        config.sac.tau = 0.25;
        let mut sac = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
        let key = "encoder.conv1.weight";
        let online = |sac: &Sac| sac.nets.representation.variables()[key].copy();
        let target = |sac: &Sac| sac.target_store().variables()[key].copy();
        assert!(sac
            .target_store()
            .variables()
            .contains_key("memory.lstm.weight_ih_l0"));
        assert_eq!(
            (online(&sac) - target(&sac)).abs().max().double_value(&[]),
            0.0
        );
        let mut rng = crate::rng::stream(5, crate::rng::Purpose::Learner, 0);
        let replay =
            crate::algo::replay::fixtures::filled_replay(sac.nets.replay_layout(), 2, &mut rng);
        let batch = replay.sample(&mut rng, 4, 8, config.prefix() as usize);
        let before = target(&sac);
        let stats = sac.update(&batch);
        assert!(stats.critic_loss.is_finite());
        // The target moved a quarter of the way to the updated online weights.
        let expected = &before * 0.75 + online(&sac) * 0.25;
        assert!((target(&sac) - expected).abs().max().double_value(&[]) < 1e-6);
        assert!((target(&sac) - online(&sac)).abs().max().double_value(&[]) > 0.0);
        let names: Vec<String> = sac.state_tensors().into_iter().map(|(n, _)| n).collect();
        assert!(names.contains(&format!("target.{key}")));
        // Off: the target holds the critic heads only.
        config.sac.target_representation = false;
        let heads = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
        assert!(heads
            .target_store()
            .variables()
            .keys()
            .all(|k| k.starts_with("critic.")));
    }

    #[test]
    fn a_bfloat16_update_moves_the_weights_as_a_float32_one_does() {
        use crate::algo::model::Precision;
        use crate::algo::networks::VALVE as dims;
        let config_in = |precision| {
            let mut config = Config::default();
            config.run.precision = precision;
            config
        };
        // Both start from the same weights (tests run in parallel and share torch's global
        // generator, so seeding it would not be enough) and see the same batches and noise.
        let initial = Sac::new(
            &config_in(Precision::Float32),
            &dims,
            &[0.0; 6],
            &[1.0; 6],
            Device::Cpu,
        )
        .state_tensors()
        .into_iter()
        .map(|(n, t)| (n, t.copy()))
        .collect::<Vec<_>>();
        let updated = |precision| {
            let config = config_in(precision);
            let mut sac = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
            assert_eq!(sac.nets.precision, precision);
            let copied = initial.iter().map(|(n, t)| (n.clone(), t.copy())).collect();
            sac.load_state_tensors(copied).unwrap();
            let before: Vec<Tensor> = sac
                .nets
                .named_variables()
                .into_iter()
                .map(|(_, t)| t.copy())
                .collect();
            let mut rng = crate::rng::stream(7, crate::rng::Purpose::Learner, 0);
            let replay =
                crate::algo::replay::fixtures::filled_replay(sac.nets.replay_layout(), 2, &mut rng);
            let (sequences, steps) = config.sequence_shape();
            for _ in 0..3 {
                let batch = replay.sample(&mut rng, sequences as usize, steps as usize, 19);
                // Our own noise: torch's generator is shared with tests running beside.
                let shape = [sequences, steps, dims.action];
                let draw = |rng: &mut crate::rng::Rng| {
                    let n = (sequences * steps * dims.action) as usize;
                    Tensor::from_slice(&crate::rng::normals(rng, n)).view(shape)
                };
                let noise = [draw(&mut rng), draw(&mut rng)];
                let stats = sac.update_with_noise(&batch, Some([&noise[0], &noise[1]]));
                assert!(stats.critic_loss.is_finite());
            }
            sac.nets
                .named_variables()
                .into_iter()
                .zip(before)
                .map(|((name, a), b)| (name, (a - b).flatten(0, -1)))
                .collect::<Vec<_>>()
        };
        let (full, half) = (updated(Precision::Float32), updated(Precision::Bfloat16));
        let cosine = |a: &Tensor, b: &Tensor| {
            (a * b).sum(Kind::Float).double_value(&[])
                / (a.norm().double_value(&[]) * b.norm().double_value(&[]) + 1e-12)
        };
        let mut worst = (String::new(), 1.0);
        for ((name, a), (_, b)) in full.iter().zip(&half) {
            assert!(a.norm().double_value(&[]) > 0.0, "{name} did not move");
            // A tensor of a few entries moves by Adam's sign-like first steps: its direction
            // is a handful of signs, which rounding may flip where a gradient is near 0.
            if a.size()[0] >= 64 {
                let c = cosine(a, b);
                if c < worst.1 {
                    worst = (name.clone(), c);
                }
            }
        }
        // Measured: 0.98 or more for every tensor, 0.99 over all.
        assert!(
            worst.1 > 0.9,
            "least aligned: {} at cosine {:.3}",
            worst.0,
            worst.1
        );
        let all = |d: &[(String, Tensor)]| {
            Tensor::cat(
                &d.iter().map(|(_, t)| t.shallow_clone()).collect::<Vec<_>>(),
                0,
            )
        };
        let overall = cosine(&all(&full), &all(&half));
        assert!(overall > 0.97, "{overall}");
    }
}
