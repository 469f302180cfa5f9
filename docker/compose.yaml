# The main job in containers: VACM trained by one learner on N env workers.
#
#   docker/build-images.sh                      # or, with a registry: docker compose build
#   docker compose -f docker/compose.yaml up --scale envserver=N
#
# (`docker-compose` where Compose is the v1 tool, as on Debian 12.) Every replica of
# `envserver` is one worker with K envs; the learner resolves the service name to all of
# them every few seconds, so workers that join are used and workers that leave are dropped
# while training goes on. The run folder is the `runs` volume: a restarted learner resumes
# from its last checkpoint. No port is published.
#
# Settings, read here and only here (defaults: the main job, scripts/main.sh):
#   VACM_MODEL            sac | vision | cognition | vacm       (vacm)
#   VACM_STEPS            env steps to train for                 (120000)
#   VACM_SEED             seed of the run                        (0)
#   VACM_RUN              run folder name in the volume          (compose)
#   VACM_ENV              gymnasium id the workers host          (vacm/ValveScrew-v0)
#   VACM_ENV_OPTION       one KEY=VALUE gymnasium.make option    (action_mode=paper)
#   VACM_ENVS_PER_WORKER  K, envs per worker                     (4)
#   VACM_TORCH_THREADS    the learner's torch threads, 0: torch's default (0)
#   VACM_ENV_TOKEN        shared token workers require, learner sends (unset: none)
#   RUST_LOG              the learner's log filter               (info)
#
# On a Swarm: docker stack deploy -c docker/compose.yaml vacm (see README, Containers).
version: "3.8"

services:
  envserver:
    build:
      context: ..
      dockerfile: docker/Dockerfile.envserver
    image: vacm/envserver:latest
    command:
      - --env
      - ${VACM_ENV:-vacm/ValveScrew-v0}
      - --num-envs
      - ${VACM_ENVS_PER_WORKER:-4}
      - --port
      - "50051"
      - --bind
      - 0.0.0.0
      - --env-option
      - ${VACM_ENV_OPTION:-action_mode=paper}
    environment:
      VACM_ENV_TOKEN: ${VACM_ENV_TOKEN:-}
    expose: ["50051"]
    healthcheck:
      test: ["CMD", "python", "-m", "envserver", "health", "127.0.0.1:50051"]
      interval: 5s
      timeout: 5s
      retries: 3
      start_period: 60s
    stop_signal: SIGTERM
    stop_grace_period: 10s
    restart: unless-stopped
    # Swarm (docker stack deploy) only; compose ignores it. dnsrr: the service name
    # resolves to every task, as it does under compose (the default, a virtual IP, would
    # hide the replicas behind one address).
    deploy:
      endpoint_mode: dnsrr

  learner:
    build:
      context: ..
      dockerfile: docker/Dockerfile.learner
    image: vacm/learner:latest
    # One DNS name, every envserver replica.
    command:
      - train
      - --model
      - ${VACM_MODEL:-vacm}
      - --steps
      - ${VACM_STEPS:-120000}
      - --seed
      - ${VACM_SEED:-0}
      - --env-addr
      - envserver:50051
      - --out
      - /runs/${VACM_RUN:-compose}
      - --resume-if-present
      - --no-progress
      - --set
      - run.torch_threads=${VACM_TORCH_THREADS:-0}
    environment:
      VACM_ENV_TOKEN: ${VACM_ENV_TOKEN:-}
      RUST_LOG: ${RUST_LOG:-info}
    depends_on:
      - envserver
    volumes:
      - runs:/runs
    # An init as PID 1: the learner's own SIGINT handler is in place only once it runs.
    init: true
    stop_signal: SIGINT
    stop_grace_period: 60s
    # A crash restarts it, and it resumes; a finished run stays finished.
    restart: on-failure
    deploy:
      restart_policy:
        condition: on-failure

volumes:
  runs:
