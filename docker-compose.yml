# The local stack: Redis, the gateway and one worker per queue, all sharing one artifact volume.
#   docker compose up --build                                   CPU stub planner, API on 127.0.0.1:8000
#   docker compose --profile gpu up --build --scale planner=0   the real LVP planner on an NVIDIA GPU instead
# (Both planners take jobs from the same queue: scale the stub to zero when the GPU one runs.)
# Settings are the LVP_ variables of shared/settings.py. LVP_API_KEYS and LVP_ALLOW_ANONYMOUS come from the caller's
# environment; LVP_MODEL_DIR names the host folder with the LVP checkpoint (mounted read-only for the GPU planner).
# BASE_IMAGE (default python:3.11-slim) and REDIS_IMAGE (default redis:7) select the images everything starts from.

x-build: &build
  context: .
  dockerfile: docker/Dockerfile
  args:
    BASE_IMAGE: ${BASE_IMAGE:-python:3.11-slim}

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

  planner:
    <<: *service
    build:
      <<: *build
      target: planner
    command: ["python", "-m", "services.planner.worker"]
    environment:
      <<: *environment
      LVP_PLANNER_BACKEND: stub

  extractor:
    <<: *service
    build:
      <<: *build
      target: extractor
    command: ["python", "-m", "services.extractor.worker"]
    environment:
      <<: *environment
      LVP_HAND_MODEL: /models/hand_landmarker.task

  executor:
    <<: *service
    build:
      <<: *build
      target: executor
    command: ["python", "-m", "services.executor.worker"]

  # Sends the plans' webhooks (the gateway's image: it loads nothing but the shared package).
  webhooks:
    <<: *service
    build:
      <<: *build
      target: gateway
    command: ["python", "-m", "services.gateway.webhook_worker"]

  planner-gpu:
    <<: *service
    profiles: ["gpu"]
    build:
      <<: *build
      target: planner-gpu
    command: ["python", "-m", "services.planner.worker"]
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
