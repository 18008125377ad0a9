#!/usr/bin/env bash
# Builds the image offline: the static binary on the host (build-static.sh),
# then the Dockerfile's `prebuilt` target from an exact tar context (only the
# files the stage copies), so neither a base image nor a cargo target dir
# goes to the daemon. Works with the legacy builder and with BuildKit.
#
#   deploy/build-image.sh [TAG]        # default tig-planner:local
set -euo pipefail
cd "$(dirname "$0")/.."
tag="${1:-tig-planner:local}"
deploy/build-static.sh
tar -c deploy/Dockerfile deploy/rootfs deploy/dist/tig |
    DOCKER_BUILDKIT="${DOCKER_BUILDKIT:-0}" docker build -f deploy/Dockerfile --target prebuilt -t "$tag" -
docker image ls "$tag"
