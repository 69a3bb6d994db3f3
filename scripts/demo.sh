#!/usr/bin/env bash
# The demo: writes the bundled lift-corner scene, simulates it with its true fabric and
# corner motion, and reports how well the simulation reproduces every camera's silhouettes.
# Outputs go to ./out/ (override with OUT=dir).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
cargo build --release --quiet --bin clothfit
out="${OUT:-out}"
rm -rf "$out/lift-corner" "$out/simulated"
./target/release/clothfit synth --preset lift-corner --out "$out/lift-corner"
./target/release/clothfit simulate "$out/lift-corner" --out "$out/simulated" --fabric truth --driven truth
echo "scene in $out/lift-corner, simulation (result.json, mesh/, masks/) in $out/simulated"
