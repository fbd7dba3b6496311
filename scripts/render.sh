#!/usr/bin/env bash
# The main job: render the built-in default scene to gigavoxels.png and print its stats.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/gigavoxels/target}"
cargo run --quiet -- render "$@"
