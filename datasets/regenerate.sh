#!/usr/bin/env bash
# Regenerates every archived dataset from datasets/MANIFEST.toml's commands (same
# seeds, virtual rig), writes them into datasets/, and prints their SHA-256 for the
# manifest. `daq` must be built: cargo build -p daq (debug and release give the same
# bits). Usage: datasets/regenerate.sh [DAQ_BINARY]
set -euo pipefail
cd "$(dirname "$0")/.."
DAQ=${1:-target/debug/daq}
for name in position-noload position-load velocity-open-loop friction-map flow-coefficient valve-timing pump-leakage; do
  rm -f "datasets/$name.mcap"
  "$DAQ" run --rig rigs/ufsc-deha.toml --experiment "experiments/$name.toml" \
    --out "datasets/$name.mcap" --speed max --seed 1
done
sha256sum datasets/*.mcap
