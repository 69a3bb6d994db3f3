# A clothfit cluster on one Docker host: a coordinator with its job store on a named volume,
# and any number of workers that register with it.
#
#   docker-compose -f docker/compose.yaml up -d --scale worker=4
#   clothfit submit scene/ --coordinator http://127.0.0.1:50051 --watch
#
# Compose-spec format (no `version:` key), read by docker-compose 1.27 and later and by
# `docker compose`. Settings come from the environment:
#
#   CLOTHFIT_BASE              runtime base image (debian:bookworm-slim; the local one:
#                              clothfit-base:bookworm, from docker/local-base.sh)
#   CLOTHFIT_BUILDER           Rust image of the builder stages (rust:1.90-bookworm)
#   CLOTHFIT_TARGET            runtime (build from source) or prebuilt (docker/dist/)
#   CLOTHFIT_TAG               image tag (latest)
#   CLOTHFIT_PORT              host port of the coordinator (50051)
#   CLOTHFIT_HEARTBEAT_MS, CLOTHFIT_WORKER_TIMEOUT_MS, CLOTHFIT_EVAL_DEADLINE_S
#                              the coordinator's --heartbeat-ms (1000), --worker-timeout-ms
#                              (5000) and --eval-deadline-s (900)
#   CLOTHFIT_THREADS           candidates each worker evaluates at once (its cores)
#   RUST_LOG                   log filter of both (info)

x-build-args: &build-args
  BASE: ${CLOTHFIT_BASE:-debian:bookworm-slim}
  BUILDER: ${CLOTHFIT_BUILDER:-rust:1.90-bookworm}

services:
  coordinator:
    image: clothfit-coordinator:${CLOTHFIT_TAG:-latest}
    build:
      context: ..
      dockerfile: docker/Dockerfile.coordinator
      target: ${CLOTHFIT_TARGET:-runtime}
      args: *build-args
    command:
      - --listen=0.0.0.0:50051
      - --data=/var/lib/clothfit
      - --heartbeat-ms=${CLOTHFIT_HEARTBEAT_MS:-1000}
      - --worker-timeout-ms=${CLOTHFIT_WORKER_TIMEOUT_MS:-5000}
      - --eval-deadline-s=${CLOTHFIT_EVAL_DEADLINE_S:-900}
      # TLS and tokens: mount the certificates and token file as secrets and add their
      # flags here.
    environment:
      RUST_LOG: ${RUST_LOG:-info}
    # Nothing but the store is written.
    read_only: true
    volumes:
      - coordinator-data:/var/lib/clothfit
    ports:
      - "${CLOTHFIT_PORT:-50051}:50051"
      # A metrics port, once there is one, is published here too.
    healthcheck:
      test: ["CMD", "clothfit-coordinator", "health", "--timeout-ms", "2000"]
      interval: 5s
      timeout: 3s
      retries: 3
      start_period: 5s
    restart: unless-stopped

  worker:
    image: clothfit-worker:${CLOTHFIT_TAG:-latest}
    build:
      context: ..
      dockerfile: docker/Dockerfile.worker
      target: ${CLOTHFIT_TARGET:-runtime}
      args: *build-args
    # Each replica advertises its own container name, which Docker's DNS resolves on the
    # project network; `$$` is a literal `$` for the shell.
    entrypoint:
      - /bin/sh
      - -c
      - >-
        exec clothfit-worker --listen 0.0.0.0:50061
        --coordinator "$$CLOTHFIT_COORDINATOR"
        --advertise "http://$$(hostname):50061"
        $${CLOTHFIT_THREADS:+--threads "$$CLOTHFIT_THREADS"} "$$@"
      - clothfit-worker
    # Further worker flags go here.
    command: []
    environment:
      CLOTHFIT_COORDINATOR: http://coordinator:50051
      CLOTHFIT_THREADS: ${CLOTHFIT_THREADS:-}
      RUST_LOG: ${RUST_LOG:-info}
    read_only: true
    depends_on:
      coordinator:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "clothfit-worker", "health", "--timeout-ms", "2000"]
      interval: 5s
      timeout: 3s
      retries: 3
      start_period: 5s
    restart: unless-stopped

volumes:
  coordinator-data:
