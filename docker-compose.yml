# The local stack: Redis, the gateway and one worker per queue, all sharing one artifact volume.
#   docker compose up --build                                   CPU stub planner, API on 127.0.0.1:8000
#   docker compose --profile gpu up --build --scale planner=0   the real LVP planner on an NVIDIA GPU instead
# (Both planners take jobs from the same queue: scale the stub to zero when the GPU one runs.)
# Settings are the LVP_ variables of shared/settings.py. LVP_API_KEYS and LVP_ALLOW_ANONYMOUS come from the caller's
# environment; LVP_MODEL_DIR names the host folder with the LVP checkpoint (mounted read-only for the GPU planner).
# BASE_IMAGE (default python:3.11-slim) and REDIS_IMAGE (default redis:7) select the images everything starts from;
# to pin them, give them by digest (BASE_IMAGE=python:3.11-slim@sha256:...). The defaults are tags: no registry
# could be reached where this file is tested, so no digest could be checked (make compose-test builds from a local
# Debian base instead, where there is nothing to pull or pin).
#
# Health: the gateway is healthy once its /readyz answers 200 (Redis reachable, a worker on every queue, free space
# on the store), each worker once it heartbeats in Redis (`python -m cli.healthcheck`, also `lvp healthcheck`);
# `docker compose ps` shows it, and every service starts only once Redis is healthy.
# Stopping: a worker finishes its running job first (RQ's warm shutdown), so each one's stop_grace_period is the
# time limit of its jobs (LVP_STAGE_TIMEOUT_S for a planner stage, LVP_JOB_TIMEOUT_S for the others); past it,
# Docker kills the worker and another one retries the job. `docker compose stop -t 10` does not wait.

x-build: &build
  context: .
  dockerfile: docker/Dockerfile
  args:
    BASE_IMAGE: ${BASE_IMAGE:-python:3.11-slim}

# A check starts a Python process: on a busy machine that alone took several seconds, so the timeout is generous.
x-check: &check
  interval: 10s
  timeout: 30s
  retries: 3

x-service: &service
  environment: &environment
    LVP_REDIS_URL: redis://redis:6379/0
    LVP_STORE: /var/lib/lvp/artifacts
  volumes:
    - artifacts:/var/lib/lvp/artifacts
  depends_on:
    redis:
      condition: service_healthy
  restart: unless-stopped

services:
  redis:
    image: ${REDIS_IMAGE:-redis:7}
    # AOF: queued jobs and plan records survive a Redis restart.
    command: ["redis-server", "--appendonly", "yes", "--dir", "/data", "--protected-mode", "no"]
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 2s
      timeout: 3s
      retries: 30
    restart: unless-stopped

  gateway:
    <<: *service
    build:
      <<: *build
      target: gateway
    command: ["python", "-m", "services.gateway"]
    environment:
      <<: *environment
      LVP_HOST: 0.0.0.0
      LVP_PORT: 8000
      LVP_API_KEYS: ${LVP_API_KEYS:-}
      LVP_ALLOW_ANONYMOUS: ${LVP_ALLOW_ANONYMOUS:-false}
    ports:
      - "127.0.0.1:8000:8000"
    healthcheck:
      <<: *check
      test: ["CMD", "python", "-m", "cli.healthcheck", "gateway"]
      start_period: 120s  # /readyz waits for a worker on every queue: as long as their start
    stop_grace_period: 15s

  planner:
    <<: *service
    build:
      <<: *build
      target: planner
    command: ["python", "-m", "services.planner.worker"]
    healthcheck:
      <<: *check
      test: ["CMD", "python", "-m", "cli.healthcheck", "worker", "planner"]
      start_period: 60s
    stop_grace_period: 30m
    environment:
      <<: *environment
      LVP_PLANNER_BACKEND: stub

  extractor:
    <<: *service
    build:
      <<: *build
      target: extractor
    command: ["python", "-m", "services.extractor.worker"]
    healthcheck:
      <<: *check
      test: ["CMD", "python", "-m", "cli.healthcheck", "worker", "extractor"]
      start_period: 120s
    stop_grace_period: 10m
    environment:
      <<: *environment
      LVP_HAND_MODEL: /models/hand_landmarker.task

  executor:
    <<: *service
    build:
      <<: *build
      target: executor
    command: ["python", "-m", "services.executor.worker"]
    healthcheck:
      <<: *check
      test: ["CMD", "python", "-m", "cli.healthcheck", "worker", "executor"]
      start_period: 120s
    stop_grace_period: 10m

  planner-gpu:
    <<: *service
    profiles: ["gpu"]
    build:
      <<: *build
      target: planner-gpu
    command: ["python", "-m", "services.planner.worker"]
    healthcheck:
      <<: *check
      test: ["CMD", "python", "-m", "cli.healthcheck", "worker", "planner"]
      start_period: 15m
    stop_grace_period: 30m
    environment:
      <<: *environment
      LVP_PLANNER_BACKEND: lvp
      LVP_MODEL_DIR: /models/lvp
    volumes:
      - artifacts:/var/lib/lvp/artifacts
      - ${LVP_MODEL_DIR:-./models}:/models/lvp:ro
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: 1
              capabilities: [gpu]

volumes:
  artifacts:
  redis-data:
