#!/usr/bin/env bash
# The learner's SAC held against a number nobody here produced: Pendulum-v1 from states,
# 20k env steps, where rl-baselines3-zoo's benchmark.md lists SAC at about -200 mean return
# (one run), with Stable-Baselines3's own SAC run beside ours on this machine, same budget,
# same seeds, one seed at a time (each gets 1 torch thread, so the two share 2 cores).
#   scripts/pendulum_check.sh                 # seeds 0 1 2, into runs/pendulum/
#   SEEDS="0" STEPS=2000 scripts/pendulum_check.sh   # a quick look
#   VACM_BIN=/path/to/vacm scripts/pendulum_check.sh
# Ours runs at SB3's settings where the learner has them (SB3's defaults with the zoo's
# learning rate 1e-3): discount 0.99, one-step targets, batch 256 single transitions, 100
# random steps first, initial temperature 1, rewards unscaled, white exploration noise, an
# actor update every critic update, no gradient clip, one update per env step with the
# actor's weights refreshed after every update. What stays ours: the asynchronous actor and
# learner over gRPC (the lead is held to 1 env step), and the log-std floor of -5 (SB3: -20).
# Then: .venv/bin/python -m vacm_analysis calibration runs/pendulum --out FIGURE.png
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
source scripts/env.sh
steps=${STEPS:-20000}
out=${OUT:-runs/pendulum}
mkdir -p "$out"
matched=(--set sac.gamma=0.99 --set sac.n_step=1 --set sac.actor_lr=1e-3 --set sac.critic_lr=1e-3
  --set sac.alpha_lr=1e-3 --set sac.init_alpha=1.0 --set sac.warmup_steps=100
  --set sac.reward_scale=1.0 --set sac.noise_correlation=0.0 --set sac.actor_every=1
  --set sac.grad_clip=1e9 --set sac.sequence_without_memory=1 --set sac.random_shift=0
  --set run.max_lead_steps=1 --set run.weight_sync_every=1 --set run.torch_threads=1
  --set run.eval_every=2000 --set run.eval_episodes=10 --set run.checkpoint_every=100000)
for seed in ${SEEDS:-0 1 2}; do
  ours=$out/vacm-sac-seed$seed
  sb3=$out/sb3-sac-seed$seed
  pids=()
  if [ ! -f "$ours/summary.json" ]; then
    rm -rf "$ours"
    ${VACM_BIN:-target/release/vacm} train --env Pendulum-v1 --model sac --seed "$seed" \
      --steps "$steps" --workers 1 --envs-per-worker 1 --out "$ours" "${matched[@]}" \
      >"$ours.log" 2>&1 &
    pids+=($!)
  fi
  if [ ! -f "$sb3/summary.json" ]; then
    .venv/bin/python scripts/sb3_reference.py --env Pendulum-v1 --seed "$seed" \
      --steps "$steps" --eval-every 2000 --eval-episodes 10 --out "$sb3" >"$sb3.log" 2>&1 &
    pids+=($!)
  fi
  [ ${#pids[@]} -eq 0 ] || wait "${pids[@]}"
  echo "seed $seed: ours $(grep -o '"eval_success": [-0-9.e]*' "$ours/summary.json"), sb3 $(grep -o '"final_return_mean": [-0-9.e]*' "$sb3/summary.json")"
done
