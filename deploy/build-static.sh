#!/usr/bin/env bash
# Builds the fully static `tig` binary on the host and puts it in
# deploy/dist/tig, for the image's offline `prebuilt` target:
#
#   deploy/build-static.sh && docker-compose -f deploy/docker-compose.yml up --build
#
# Needs cargo (rustup's stable toolchain). Honours CARGO_TARGET_DIR.
set -euo pipefail
cd "$(dirname "$0")/.."
triple=x86_64-unknown-linux-gnu
target_dir="${CARGO_TARGET_DIR:-$PWD/target}"
# crt-static links glibc statically; --target is required, or proc-macro
# crates are built static too and fail to load.
RUSTFLAGS='-C target-feature=+crt-static' \
    cargo build --release --locked --bin tig --target "$triple"
bin="$target_dir/$triple/release/tig"
if ldd "$bin" 2>&1 | grep -q '=>'; then
    echo "build-static: $bin is dynamically linked" >&2
    exit 1
fi
mkdir -p deploy/dist
# Stripped: the release profile keeps line tables for backtraces, which would
# triple the image size.
cp "$bin" deploy/dist/tig.tmp
strip deploy/dist/tig.tmp 2>/dev/null || true
mv deploy/dist/tig.tmp deploy/dist/tig
ls -l deploy/dist/tig
