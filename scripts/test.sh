#!/usr/bin/env bash
# The whole test suite, with its own set-up. Used by the README and by .ci/run.
set -euo pipefail
cd "$(dirname "$0")/.."
# GPU tests (T2/T3) run on Mesa's software Vulkan driver (lavapipe) when no GPU is present;
# under CI=true a missing adapter fails them. Install it when missing.
if ! ls /usr/share/vulkan/icd.d/lvp_icd.*.json >/dev/null 2>&1; then
  if command -v apt-get >/dev/null 2>&1; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq mesa-vulkan-drivers >/dev/null
  else
    echo "scripts/test.sh: install Mesa's Vulkan drivers (lavapipe) to run the GPU tests" >&2
  fi
fi
export WGPU_BACKEND="${WGPU_BACKEND:-vulkan}"
# Compiled dependencies are reused across clones (CI builds in a fresh clone).
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/gigavoxels/target}"
# The examples as real binaries (tests/examples.rs runs them headless); `cargo test`'s own
# example targets would be test harnesses.
cargo build --examples
# GPU tests share one software device: run test binaries' tests one at a time.
cargo test --lib --bins --tests --no-fail-fast "$@" -- --test-threads=1
