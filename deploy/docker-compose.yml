# The tig-planner stack:
#
#   deploy/build-image.sh                                # static binary + image, offline
#   docker-compose -f deploy/docker-compose.yml up -d    # or: docker compose ...
#   docker-compose -f deploy/docker-compose.yml --profile dispatcher up   # + the example dispatcher
#
# Every setting is an environment variable with a default (put overrides in
# deploy/.env or the shell). `tig serve --help` lists what each TIG_* means.
services:
  planner:
    image: ${TIG_IMAGE:-tig-planner:local}
    build:
      # Repository root: the `source` target compiles the crate. The default
      # `prebuilt` target needs deploy/dist/tig from deploy/build-static.sh.
      context: ..
      dockerfile: deploy/Dockerfile
      target: ${TIG_BUILD_TARGET:-prebuilt}
      args:
        RUNTIME_IMAGE: ${TIG_RUNTIME_IMAGE:-scratch}
        RUST_IMAGE: ${TIG_RUST_IMAGE:-rust:1.95-bookworm}
    environment:
      TIG_ADDR: 0.0.0.0:50051
      TIG_HEALTH_ADDR: 127.0.0.1:50051
      TIG_LOG_FORMAT: ${TIG_LOG_FORMAT:-json}
      TIG_LOG: ${TIG_LOG:-info}
      TIG_MAX_MAPS: ${TIG_MAX_MAPS:-1000}
      TIG_MAX_OBSTACLES: ${TIG_MAX_OBSTACLES:-20000}
      TIG_MAX_FLIGHTS: ${TIG_MAX_FLIGHTS:-10000}
      TIG_MAX_WATCHERS: ${TIG_MAX_WATCHERS:-1000}
      TIG_MAX_MESSAGE_BYTES: ${TIG_MAX_MESSAGE_BYTES:-4194304}
      TIG_REQUEST_TIMEOUT_MS: ${TIG_REQUEST_TIMEOUT_MS:-30000}
      TIG_CONCURRENCY_LIMIT: ${TIG_CONCURRENCY_LIMIT:-256}
      TIG_QUOTA_MAPS: ${TIG_QUOTA_MAPS:-100}
      TIG_QUOTA_OBSTACLES: ${TIG_QUOTA_OBSTACLES:-20000}
      TIG_QUOTA_FLIGHTS: ${TIG_QUOTA_FLIGHTS:-1000}
      TIG_QUOTA_WATCHERS: ${TIG_QUOTA_WATCHERS:-100}
      TIG_QUOTA_PLANS_PER_S: ${TIG_QUOTA_PLANS_PER_S:-100}
      TIG_QUOTA_PLAN_BURST: ${TIG_QUOTA_PLAN_BURST:-200}
      TIG_DRAIN_TIMEOUT_MS: ${TIG_DRAIN_TIMEOUT_MS:-10000}
      # Maps, versions and flights survive restarts in the named volume below.
      TIG_STORE: ${TIG_STORE:-redb}
      TIG_DATA_DIR: /data
      TIG_MAX_VERSIONS: ${TIG_MAX_VERSIONS:-16}
    ports:
      - "${TIG_HOST_ADDR:-127.0.0.1}:${TIG_PORT:-50051}:50051"
    healthcheck:
      # The binary answers the probe itself (grpc.health.v1 Check of the
      # planner service, which turns NOT_SERVING when shutdown starts): the
      # image has no shell.
      test: ["CMD", "/usr/local/bin/tig", "health", "--addr", "127.0.0.1:50051", "--service", "tig.v1.PlannerService", "--timeout-ms", "2000"]
      interval: 5s
      timeout: 3s
      retries: 3
      start_period: 5s
    restart: unless-stopped
    # Longer than TIG_DRAIN_TIMEOUT_MS, so the graceful drain finishes before SIGKILL.
    stop_grace_period: 15s
    # Read-only but for the data volume.
    read_only: true
    volumes:
      - tig-data:/data
    cap_drop: [ALL]
    security_opt: ["no-new-privileges:true"]

  # The example dispatcher (clients/python/examples/dispatcher.py): optional,
  # started with `--profile dispatcher`. Its image is built from PYTHON_IMAGE,
  # which must be pullable or present locally.
  dispatcher:
    profiles: ["dispatcher"]
    image: ${TIG_DISPATCHER_IMAGE:-tig-dispatcher:local}
    build:
      context: ..
      dockerfile: deploy/dispatcher.Dockerfile
      args:
        PYTHON_IMAGE: ${TIG_PYTHON_IMAGE:-python:3.11-slim}
    command: ["--addr", "planner:50051", "--timeout", "60"]
    depends_on:
      planner:
        condition: service_healthy
    restart: on-failure
    read_only: true
    cap_drop: [ALL]
    security_opt: ["no-new-privileges:true"]

volumes:
  # The planner's durable store (redb). `docker-compose down` keeps it;
  # `down -v` deletes it.
  tig-data:
