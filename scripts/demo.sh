#!/usr/bin/env bash
# The demo: `clothfit demo` synthesises the lift-corner scene, starts a coordinator and two
# worker processes on loopback, fits the scene as a job, writes the result directory and
# prints its accuracy against the truth. Outputs go to ./clothfit-demo/ (override with
# OUT=dir); extra arguments go to `clothfit demo` (e.g. --frames 40).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo build --release --quiet --bin clothfit
exec ./target/release/clothfit demo --out "${OUT:-clothfit-demo}" "$@"
