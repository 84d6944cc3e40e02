# FroD meshing service with the RQ backend: one API server, two workers, Redis.
#   docker compose -f docker/compose.yaml up --build
# The API is then on http://127.0.0.1:8000 (OpenAPI UI at /docs).
# `--profile embedded` starts instead a single self-contained server (SQLite job store) on 8001.
#
# Settings from the environment (all optional):
#   FROD_BASE_IMAGE      base image of the build (see docker/Dockerfile, ARG BASE)
#   FROD_REDIS_IMAGE     Redis image (default redis:7-alpine); docker/redis.Dockerfile makes one
#                        from Debian's redis-server where no registry is reachable
#   FROD_API_PORT, FROD_EMBEDDED_PORT   loopback ports published for the API (8000, 8001)
#   FROD_API_KEYS, FROD_API_KEY_HASHES, FROD_CORS_ORIGINS   passed on when set
#                        (see service/settings.py)
# Behind a TLS-inspecting proxy give pip its CA on the command line:
#   docker compose -f docker/compose.yaml build --build-arg PIP_CERT="$(cat corporate-ca.pem)"
# (and PIP_INDEX_URL=... for another index).
#
# Podman: `podman-compose` 1.0 runs this file (docker/container_test.py does, with
# BUILDAH_FORMAT=docker so that the image keeps its HEALTHCHECK). It ignores `profiles`, so name
# the services to start (`podman-compose -f docker/compose.yaml up -d redis api worker`), and it
# leaves `${VAR:-}` (an empty default) unreplaced, which is why optional settings are given as
# bare names, passed through only when set.

x-frod-image: &frod-image
  image: frod:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile
    args:
      BASE: ${FROD_BASE_IMAGE:-python:3.11-slim-bookworm}
  # No `init: true`: the image's entrypoint is tini, which reaps the job processes.
  restart: unless-stopped
  read_only: true
  tmpfs:
    - /tmp
  security_opt:
    - no-new-privileges:true

x-frod-rq-env: &frod-rq-env
  FROD_BACKEND: rq
  FROD_REDIS_URL: redis://redis:6379/0
  FROD_JOB_TIMEOUT_S: ${FROD_JOB_TIMEOUT_S:-600}
  FROD_MAX_TRIANGLES: ${FROD_MAX_TRIANGLES:-5000000}
  FROD_API_KEYS:
  FROD_API_KEY_HASHES:

services:
  redis:
    image: ${FROD_REDIS_IMAGE:-redis:7-alpine}
    # Protected mode off as in the official image (Debian's redis-server keeps it on): Redis is
    # reachable only on the compose network, from the api and worker containers.
    command: ["redis-server", "--appendonly", "yes", "--protected-mode", "no"]
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  api:
    <<: *frod-image
    command: ["serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "2"]
    environment:
      <<: *frod-rq-env
      FROD_CORS_ORIGINS:
      FROD_MAX_BODY_BYTES: ${FROD_MAX_BODY_BYTES:-16777216}
    ports:
      - "127.0.0.1:${FROD_API_PORT:-8000}:8000"
    volumes:
      - api-cache:/var/lib/frod   # converted downloads only: results live in Redis
    depends_on:
      redis:
        condition: service_healthy

  worker:
    <<: *frod-image
    command: ["worker"]
    environment: *frod-rq-env
    deploy:
      replicas: 2          # concurrency of the rq backend = number of workers
    stop_grace_period: 30s # a warm shutdown lets the running job finish
    healthcheck:
      # A string (CMD-SHELL): podman-compose 1.0 consumes a list's "CMD" once per replica.
      test: python -c "import os, redis; redis.Redis.from_url(os.environ['FROD_REDIS_URL']).ping()"
      interval: 15s
      timeout: 5s
      retries: 3
    depends_on:
      redis:
        condition: service_healthy

  embedded:
    <<: *frod-image
    profiles: ["embedded"]
    environment:
      FROD_BACKEND: embedded
      FROD_MAX_CONCURRENT_JOBS: ${FROD_MAX_CONCURRENT_JOBS:-2}
    ports:
      - "127.0.0.1:${FROD_EMBEDDED_PORT:-8001}:8000"
    volumes:
      - frod-data:/var/lib/frod

volumes:
  redis-data:
  api-cache:
  frod-data:
