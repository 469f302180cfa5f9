# docker compose -f docker/compose.yaml up --scale envserver=N
# Env workers scale independently: every replica of `envserver` is one worker with K envs.
name: vacm
services:
  envserver:
    build:
      context: ..
      dockerfile: docker/Dockerfile.envserver
    image: vacm/envserver:latest
    # The paper's 6-D action mode (abduction and flexion per finger), as scripts/main.sh.
    command: ["--env", "vacm/ValveScrew-v0", "--num-envs", "8", "--port", "50051", "--bind", "0.0.0.0", "--env-option", "action_mode=paper"]
    expose: ["50051"]
    healthcheck:
      test: ["CMD", "python", "-m", "envserver", "health", "127.0.0.1:50051"]
      interval: 10s
      timeout: 5s
      start_period: 60s
    stop_signal: SIGTERM
    stop_grace_period: 10s
    restart: unless-stopped
  learner:
    build:
      context: ..
      dockerfile: docker/Dockerfile.learner
    image: vacm/learner:latest
    # One DNS name, every envserver replica: the learner resolves it to all of them.
    command: ["train", "--model", "vacm", "--env-addr", "envserver:50051", "--out", "/runs/compose", "--no-progress"]
    depends_on:
      envserver:
        condition: service_healthy
    volumes:
      - ../runs:/runs
    stop_signal: SIGINT
    stop_grace_period: 60s
