# The local stack: Redis, the gateway and one worker per queue, all sharing one artifact volume.
#   docker compose up --build                                   CPU stub planner, API on 127.0.0.1:8000
#   docker compose --profile gpu up --build --scale planner=0   the real LVP planner on an NVIDIA GPU instead
#   docker compose --env-file docker/s3.env up --build          artifacts in S3: the `s3` profile's radosgw
# (Both planners take jobs from the same queue: scale the stub to zero when the GPU one runs.)
# Settings are the LVP_ variables of shared/settings.py. LVP_API_KEYS and LVP_ALLOW_ANONYMOUS come from the caller's
# environment; LVP_MODEL_DIR names the host folder with the LVP checkpoint (mounted read-only for the GPU planner).
# BASE_IMAGE (default python:3.11-slim) and REDIS_IMAGE (default redis:7) select the images everything starts from;
# to pin them, give them by digest (BASE_IMAGE=python:3.11-slim@sha256:...). The defaults are tags: no registry
# could be reached where this file is tested, so no digest could be checked (make compose-test builds from a local
# Debian base instead, where there is nothing to pull or pin).
# LVP_STORE (default: the shared artifacts volume) may name a bucket, s3://BUCKET/PREFIX, at LVP_S3_ENDPOINT_URL
# (default: the s3 profile's radosgw) with the AWS_ credentials (default: the keys that radosgw is given).
# Metrics: the gateway's /metrics (port 8000) tells requests, plans, queues and workers; each worker serves its own
# job metrics on LVP_METRICS_PORT (planner 9101, extractor 9102, executor 9103): scrape all four. LVP_METRICS_KEY,
# LVP_LOG_FORMAT and LVP_LOG_LEVEL come from the caller's environment.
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

x-s3-keys: &s3-keys
  AWS_ACCESS_KEY_ID: ${AWS_ACCESS_KEY_ID:-lvp-compose}
  AWS_SECRET_ACCESS_KEY: ${AWS_SECRET_ACCESS_KEY:-lvp-compose-secret}

# A check starts a Python process: on a busy machine that alone took several seconds, so the timeout is generous.
x-check: &check
  interval: 10s
  timeout: 30s
  retries: 3

x-service: &service
  environment: &environment
    <<: *s3-keys
    LVP_REDIS_URL: redis://redis:6379/0
    LVP_STORE: ${LVP_STORE:-/var/lib/lvp/artifacts}
    LVP_S3_ENDPOINT_URL: ${LVP_S3_ENDPOINT_URL:-http://s3:7480}
    AWS_DEFAULT_REGION: us-east-1
    LVP_LOG_FORMAT: ${LVP_LOG_FORMAT:-text}
    LVP_LOG_LEVEL: ${LVP_LOG_LEVEL:-info}
    LVP_METRICS_KEY: ${LVP_METRICS_KEY:-}
    LVP_METRICS_HOST: 0.0.0.0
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

  # Profile s3: a one-node Ceph cluster with radosgw (docker/Dockerfile's radosgw stage), a user with the AWS_ keys
  # above and the bucket `lvp`; objects live in memory, so they go with the container.
  s3:
    profiles: ["s3"]
    build:
      <<: *build
      target: radosgw
    environment:
      S3_TEST_BUCKET: lvp
      S3_TEST_ACCESS_KEY: ${AWS_ACCESS_KEY_ID:-lvp-compose}
      S3_TEST_SECRET_KEY: ${AWS_SECRET_ACCESS_KEY:-lvp-compose-secret}
    healthcheck:
      test: ["CMD", "test", "-f", "/var/lib/lvp-s3/env"]
      interval: 2s
      timeout: 3s
      retries: 60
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
      LVP_METRICS_PORT: 9101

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
      LVP_METRICS_PORT: 9102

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
    environment:
      <<: *environment
      LVP_METRICS_PORT: 9103

  # Sends the plans' webhooks (the gateway's image: it loads nothing but the shared package).
  webhooks:
    <<: *service
    build:
      <<: *build
      target: gateway
    command: ["python", "-m", "services.gateway.webhook_worker"]
    healthcheck:
      <<: *check
      test: ["CMD", "python", "-m", "cli.healthcheck", "worker", "webhooks"]
      start_period: 60s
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
      LVP_METRICS_PORT: 9101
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
