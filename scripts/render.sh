#!/usr/bin/env bash
# The main job: render the built-in default scene with the GPU pass to gigavoxels.png and
# print its stats (falls back to the CPU renderer when no adapter exists).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/setup.sh
cargo run --quiet -- render "$@"
