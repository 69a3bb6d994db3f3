#!/usr/bin/env bash
# Runs every test of the workspace (unit, stress, end-to-end) after installing what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo test --workspace --locked
