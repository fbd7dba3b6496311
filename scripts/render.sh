#!/usr/bin/env bash
# The main job: render the built-in default scene with the GPU pass to gigavoxels.png and
# print its stats (falls back to the CPU renderer when no adapter exists).
set -euo pipefail
cd "$(dirname "$0")/.."
if ! ls /usr/share/vulkan/icd.d/*.json >/dev/null 2>&1 && command -v apt-get >/dev/null 2>&1; then
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq mesa-vulkan-drivers >/dev/null || true
fi
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/gigavoxels/target}"
cargo run --quiet -- render "$@"
