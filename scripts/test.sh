#!/usr/bin/env bash
# The whole test suite, with its own set-up. Used by the README and by .ci/run.
set -euo pipefail
cd "$(dirname "$0")/.."
# GPU tests (T2/T3) run on Mesa's software Vulkan driver (lavapipe) when no GPU is present;
# under CI=true a missing adapter fails them. setup.sh installs it when missing.
source scripts/setup.sh
# The S3 tests start and stop their own SeaweedFS server on loopback.
gv_install_seaweedfs
# The examples as real binaries (tests/examples.rs runs them headless); `cargo test`'s own
# example targets would be test harnesses.
cargo build --examples
# GPU tests share one software device: run test binaries' tests one at a time.
cargo test --lib --bins --tests --no-fail-fast "$@" -- --test-threads=1
