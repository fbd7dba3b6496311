#!/usr/bin/env bash
# The whole test suite, with its own set-up. Used by the README and by .ci/run.
set -euo pipefail
cd "$(dirname "$0")/.."
# Compiled dependencies are reused across clones (CI builds in a fresh clone).
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/gigavoxels/target}"
# Tier T0 (pure CPU) needs no system packages beyond the Rust toolchain.
cargo test --all-targets --no-fail-fast "$@"
