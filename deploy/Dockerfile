# The tig-planner image: the `tig` binary, fully static, on an empty root
# filesystem (FROM scratch), running as an unprivileged user. No shell, no
# package manager, no build toolchain in the final image.
#
# Two ways to get the binary in; both end in the same runtime stage:
#
#   --target prebuilt   (offline; what docker-compose.yml and CI use)
#       The binary is built on the host first by deploy/build-static.sh and
#       copied in. Needs no base image at all, so it works where no image
#       registry is reachable:
#           deploy/build-static.sh
#           docker build -f deploy/Dockerfile --target prebuilt -t tig-planner .
#
#   --target source     (the default target: the usual upstream images)
#       Compiles inside the Rust image named by RUST_IMAGE:
#           docker build -f deploy/Dockerfile -t tig-planner .
#
# Build arguments (both paths):
#   RUNTIME_IMAGE  base of the final image, default `scratch`; e.g.
#                  gcr.io/distroless/static-debian12 or debian:bookworm-slim
#                  if you want CA certificates or a shell for debugging.
#   RUST_IMAGE     the build image of the source path, default rust:1.95-bookworm.
#
# Stages run in file order under the legacy builder (docker-compose 1.x, or
# DOCKER_BUILDKIT=0), which builds every stage up to the target: that is why
# `prebuilt` comes before the Rust stage, so the offline path never pulls it.

ARG RUNTIME_IMAGE=scratch
ARG RUST_IMAGE=rust:1.95-bookworm

# ---- runtime: everything but the binary ------------------------------------
FROM ${RUNTIME_IMAGE} AS runtime
# A passwd/group naming the unprivileged user (uid 10001), for tools that
# look the user up; the process needs nothing else from the filesystem.
COPY deploy/rootfs/etc/passwd deploy/rootfs/etc/group /etc/
# The durable store's directory, owned by the server's user: a named volume
# mounted here starts with this owner (docker-compose.yml).
COPY --chown=10001:10001 deploy/rootfs/data/ /data/
# The same for the JWT key pair and tokens of the compose stack (tig-auth).
COPY --chown=10001:10001 deploy/rootfs/auth/ /auth/
USER 10001:10001
# Configuration is by environment variable (every `tig serve` flag has one,
# see `tig serve --help`). Listen on all interfaces inside the container;
# the health probe asks the server over loopback.
ENV TIG_ADDR=0.0.0.0:50051 \
    TIG_DATA_DIR=/data \
    TIG_HEALTH_ADDR=127.0.0.1:50051 \
    TIG_LOG_FORMAT=json \
    TIG_LOG=info
EXPOSE 50051
# The binary probes itself: a scratch image has no shell or curl.
HEALTHCHECK --interval=5s --timeout=3s --start-period=5s --retries=3 \
    CMD ["/usr/local/bin/tig", "health", "--service", "tig.v1.PlannerService"]
# SIGTERM starts the server's graceful shutdown (health NOT_SERVING, streams
# end, bounded drain).
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/tig"]
CMD ["serve"]
LABEL org.opencontainers.image.title="tig-planner" \
      org.opencontainers.image.description="Tangent Intersection Guidance UAV path planner, gRPC service"

# ---- prebuilt: the static binary from the host (deploy/build-static.sh) -----
FROM runtime AS prebuilt
COPY deploy/dist/tig /usr/local/bin/tig

# ---- build: compile inside the upstream Rust image ---------------------------
FROM ${RUST_IMAGE} AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock build.rs ./
COPY proto proto
COPY src src
COPY crates crates
COPY examples examples
# crt-static links glibc in; the explicit --target keeps proc-macro crates
# dynamic (they are loaded by the compiler, not shipped).
RUN RUSTFLAGS='-C target-feature=+crt-static' \
    cargo build --release --locked --bin tig --target x86_64-unknown-linux-gnu \
 && cp target/x86_64-unknown-linux-gnu/release/tig /tig \
 && strip /tig

# ---- source: the default target ----------------------------------------------
FROM runtime AS source
COPY --from=build /tig /usr/local/bin/tig
