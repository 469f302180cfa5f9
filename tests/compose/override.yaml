# The compose test's changes to docker/compose.yaml: the mock env (fast, no MuJoCo) and a
# small, quick SAC that checkpoints often and drops a silent worker within seconds.
version: "3.8"

services:
  envserver:
    command:
      - --env
      - vacm/Mock-v0
      - --num-envs
      - "2"
      - --port
      - "50051"
      - --bind
      - 0.0.0.0
      - --env-option
      - episode_steps=20
      - --env-option
      - step_delay=0.002
    # The test stops and starts workers itself.
    restart: "no"

  learner:
    command:
      - train
      - --model
      - sac
      - --steps
      - "10000000"
      - --env-addr
      - envserver:50051
      - --out
      - /runs/test
      - --resume-if-present
      - --no-progress
      - --set
      - sac.batch=32
      - --set
      - sac.warmup_steps=200
      - --set
      - sac.replay_capacity=20000
      - --set
      - run.checkpoint_every=400
      - --set
      - run.eval_every=0
      - --set
      - run.worker_deadline_s=4
      - --set
      - run.rediscover_every_s=1
      - --set
      - run.torch_threads=1
    restart: "no"
