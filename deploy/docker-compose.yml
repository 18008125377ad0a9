# The tig-planner stack:
#
#   deploy/build-image.sh                                # static binary + image, offline
#   docker-compose -f deploy/docker-compose.yml up -d    # or: docker compose ...
#   docker-compose -f deploy/docker-compose.yml --profile dispatcher up   # + the example dispatcher
#
# Every setting is an environment variable with a default (put overrides in
# deploy/.env or the shell). `tig serve --help` lists what each TIG_* means.
#
# Auth is on (--auth jwt). On first start `auth-init` writes a key pair into
# the `tig-auth` volume; on every `up`, `token-dispatcher` and `token-vehicle`
# sign fresh tokens there with it (docs/deployment.md, Authentication).

# The planner image, and how a one-shot `tig token` job runs in it: the
# same scratch image, read-only but for the tig-auth volume.
x-image: &image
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
x-token-job: &token-job
  <<: *image
  restart: "no"
  read_only: true
  volumes:
    - tig-auth:/auth
  cap_drop: [ALL]
  security_opt: ["no-new-privileges:true"]

services:
  # The signing key pair, made once: --keep leaves an existing pair alone,
  # so this job succeeds on every start and never replaces the key.
  auth-init:
    <<: *token-job
    command: ["token", "keygen", "--keep", "--private", "/auth/jwt.key", "--public", "/auth/jwt.pub"]

  # Fresh tokens on every `up`: the dispatcher's (read and write) and a
  # vehicle's (report only), for tenant TIG_TENANT.
  token-dispatcher:
    <<: *token-job
    command: ["token", "--key", "/auth/jwt.key", "--issuer", "${TIG_JWT_ISSUER:-tig-compose}",
              "--audience", "${TIG_JWT_AUDIENCE:-tig-planner}", "--tenant", "${TIG_TENANT:-default}",
              "--subject", "dispatcher", "--scope", "planner.read planner.write",
              "--ttl", "${TIG_TOKEN_TTL:-24h}", "--out", "/auth/dispatcher.token"]
    depends_on:
      auth-init:
        condition: service_completed_successfully
  token-vehicle:
    <<: *token-job
    command: ["token", "--key", "/auth/jwt.key", "--issuer", "${TIG_JWT_ISSUER:-tig-compose}",
              "--audience", "${TIG_JWT_AUDIENCE:-tig-planner}", "--tenant", "${TIG_TENANT:-default}",
              "--subject", "vehicle", "--scope", "planner.report",
              "--ttl", "${TIG_TOKEN_TTL:-24h}", "--out", "/auth/vehicle.token"]
    depends_on:
      auth-init:
        condition: service_completed_successfully

  planner:
    <<: *image
    depends_on:
      auth-init:
        condition: service_completed_successfully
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
      # Every planner call needs a bearer JWT signed by auth-init's key;
      # health (the healthcheck below) and reflection stay open.
      TIG_AUTH: jwt
      TIG_JWT_KEY: /auth/jwt.pub
      TIG_JWT_ISSUER: ${TIG_JWT_ISSUER:-tig-compose}
      TIG_JWT_AUDIENCE: ${TIG_JWT_AUDIENCE:-tig-planner}
      # Prometheus metrics at http://planner:9464/metrics (docs/metrics.md):
      # plain HTTP, no token; keep it inside the network that scrapes it.
      TIG_METRICS_ADDR: 0.0.0.0:9464
    ports:
      - "${TIG_HOST_ADDR:-127.0.0.1}:${TIG_PORT:-50051}:50051"
      - "${TIG_HOST_ADDR:-127.0.0.1}:${TIG_METRICS_PORT:-9464}:9464"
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
      - tig-auth:/auth:ro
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
    command: ["--addr", "planner:50051", "--timeout", "60", "--token-file", "/auth/dispatcher.token"]
    depends_on:
      planner:
        condition: service_healthy
      token-dispatcher:
        condition: service_completed_successfully
    restart: on-failure
    # The token jobs' user, so it may read dispatcher.token (mode 0600).
    user: "10001:10001"
    volumes:
      - tig-auth:/auth:ro
    read_only: true
    cap_drop: [ALL]
    security_opt: ["no-new-privileges:true"]

volumes:
  # The planner's durable store (redb). `docker-compose down` keeps it;
  # `down -v` deletes it.
  tig-data:
  # The signing key pair (jwt.key, jwt.pub) and the tokens, owned by uid
  # 10001. `down -v` deletes it: the next `up` makes a new key, and tokens
  # signed with the old one stop working.
  tig-auth:
