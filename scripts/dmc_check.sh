#!/usr/bin/env bash
# The learner's SAC from pixels held against DrQ's published curves (Kostrikov, Yarats and
# Fergus 2020; every seed in github.com/denisyarats/drq, data/dmc_planet_bench.csv) at the
# PlaNet benchmark's settings: 84x84 camera-0 frames, three stacked (C = 9), action repeat 8
# on cartpole-swingup (4 on ball_in_cup-catch), 100k env steps counting every repeated step.
# The learner counts policy steps, so 100k env steps are 12.5k of them at repeat 8.
#   scripts/dmc_check.sh                        # cartpole-swingup, seeds 0 1 2, runs/dmc/
#   SEEDS="0" LIMIT=2700 scripts/dmc_check.sh   # one seed, stopped after 45 min (resumable:
#                                               # run it again and it continues)
#   TASK=ball_in_cup-catch REPEAT=4 scripts/dmc_check.sh
# DrQ's settings where the learner has them: discount 0.99, one-step targets, learning rates
# 1e-3, initial temperature 0.1, target rate 0.01, an actor update every second critic
# update, 1000 random policy steps first, random shifts of 4 pixels, rewards unscaled, no
# gradient clip, white exploration noise, single transitions, acting held to the updates
# (one update per policy step, the lead held to 1 step), and float32 arithmetic as DrQ's
# (PRECISION=auto would pick bfloat16 where the CPU has AMX: faster, but Q values in the
# hundreds round to steps of 1-4 there). What stays ours: the
# 2-layer 16/32-channel encoder (DrQ: 4 layers of 32 and a 50-D feature), 256 hidden units
# (DrQ: 1024), batch 256 (DrQ: 512), and the asynchronous actor and learner over gRPC.
# Then: .venv/bin/python -m vacm_analysis curves runs/dmc/* --out FIGURE.png (x: policy
# steps; multiply by REPEAT for DrQ's env steps).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
source scripts/env.sh
source scripts/run_helpers.sh
scripts/setup_dmc.sh
task=${TASK:-cartpole-swingup}
repeat=${REPEAT:-8}
policy_steps=$((${ENV_STEPS:-100000} / repeat))
out=${OUT:-runs/dmc}
mkdir -p "$out"
drq=(--set sac.gamma=0.99 --set sac.n_step=1 --set sac.actor_lr=1e-3 --set sac.critic_lr=1e-3
  --set sac.alpha_lr=1e-3 --set sac.init_alpha=0.1 --set sac.tau=0.01 --set sac.actor_every=2
  --set sac.warmup_steps=1000 --set sac.random_shift=4 --set sac.reward_scale=1.0
  --set sac.grad_clip=1e9 --set sac.noise_correlation=0.0 --set sac.sequence_without_memory=1
  --set run.max_lead_steps=1 --set run.weight_sync_every=1 --set run.torch_threads=1
  --set run.precision="${PRECISION:-float32}"
  --set run.eval_every=$((10000 / repeat)) --set run.eval_episodes=5
  --set run.checkpoint_every=$((10000 / repeat)))
named=()
for seed in ${SEEDS:-0 1 2}; do
  run=$out/sac-$task-seed$seed
  limit=(--set run.wall_time_limit_s="${LIMIT:-36000}")
  if [ -f "$run/checkpoint/state.json" ]; then
    args=(train --resume "$run" "${limit[@]}")
  else
    args=(train --model sac --seed "$seed" --steps "$policy_steps" --workers 1 --envs-per-worker 1
      --env "dm_control/$task-v0" --env-option pixels=84 --env-option frame_stack=3
      --env-option action_repeat="$repeat" --out "$run" "${drq[@]}" "${limit[@]}")
  fi
  VACM_PYTHON=.venv-dmc/bin/python ${VACM_BIN:-target/release/vacm} "${args[@]}" >>"$run.log" 2>&1 &  # a resume appends
  named+=("$run=$!")
done
wait_named INT "${named[@]}"
