#!/usr/bin/env bash
# CI for the Python client (called by .ci/run). Installs what it needs with
# pip into a fresh virtualenv, checks the committed stubs against proto/,
# installs the package the way users do (pip install ./clients/python), checks it
# ships py.typed, type-checks it with mypy, builds the `tig` server binary with
# cargo and runs the pytest suite against it.
# Exits non-zero on any failure.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
cd "$repo"
step() { printf '\n==> python client: %s\n' "$*"; }
t0=$SECONDS

step "virtualenv and dependencies"
venv="${TIG_PY_VENV:-${TMPDIR:-/tmp}/tig-client-ci-venv}"
python=python3
if command -v python3.11 >/dev/null 2>&1; then python=python3.11; fi
if "$python" -m venv --clear "$venv" >/dev/null 2>&1; then
    py="$venv/bin/python"
else
    # No venv module (e.g. a Debian python without python3-venv): use the
    # interpreter itself, allowed past PEP 668 for this CI machine.
    echo "no venv module; installing into $python itself"
    export PIP_BREAK_SYSTEM_PACKAGES=1
    py="$python"
fi
"$py" --version
"$py" -m pip install --quiet --disable-pip-version-check \
    "grpcio-tools==1.86.0" "pytest>=8" "pytest-asyncio>=0.23" \
    "mypy==2.4.1" "types-protobuf==7.35.1.20261215" "types-grpcio==1.85.0.20261028" \
    "types-grpcio-health-checking==1.0.0.20261021"

step "stubs match proto/ (python clients/python/tools/gen_stubs.py --check)"
"$py" clients/python/tools/gen_stubs.py --check

step "pip install ./clients/python"
"$py" -m pip install --quiet --disable-pip-version-check ./clients/python
# The installed package, not the source tree, must be what the tests import.
(cd /tmp && "$py" -c 'import tig_client, sys; assert "site-packages" in tig_client.__file__, tig_client.__file__; print("tig_client", tig_client.__version__, "from", tig_client.__file__)')

# Users' type checkers see the package's annotations only through py.typed.
(cd /tmp && "$py" -c 'import importlib.resources as r; assert r.files("tig_client").joinpath("py.typed").is_file(), "py.typed not installed"')

step "mypy (configured in clients/python/pyproject.toml)"
(cd "$here" && "$py" -m mypy)

step "tig server binary (cargo build --bin tig)"
if [ -z "${TIG_BIN:-}" ]; then
    cargo build --quiet --bin tig
    TIG_BIN="${CARGO_TARGET_DIR:-$repo/target}/debug/tig"
fi
export TIG_BIN
"$TIG_BIN" --version 2>/dev/null || ls -l "$TIG_BIN"

step "pytest (real server on ephemeral ports)"
cd "$here"
"$py" -m pytest -q -p no:cacheprovider tests "$@"

printf '\n==> python client: passed in %ss\n' "$((SECONDS - t0))"
