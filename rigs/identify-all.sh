#!/usr/bin/env bash
# Builds rigs/ufsc-deha-identified.toml: the documented rig with every identification
# result of the archived datasets applied (identify → write-rig, one experiment after
# the other). Usage: rigs/identify-all.sh [IDENTIFY_BINARY]
set -euo pipefail
cd "$(dirname "$0")/.."
ID=${1:-target/debug/identify}
OUT=rigs/ufsc-deha-identified.toml
cp rigs/ufsc-deha.toml "$OUT"
"$ID" friction datasets/friction.mcap --rig "$OUT" --write-rig "$OUT"
"$ID" flow-coefficient datasets/flow-coefficient.mcap --rig "$OUT" --write-rig "$OUT"
"$ID" pump-leakage datasets/pump-leakage.mcap --rig "$OUT" --write-rig "$OUT"
# The valve-timing bench: 50 cm^3 at port 1, 14 L/min (experiments/valve-timing.toml).
"$ID" valve-timing datasets/valve-timing.mcap --rig "$OUT" --write-rig "$OUT" --bench-volume 5e-5 --bench-flow 2.3333e-4
target/debug/daq rig check "$OUT" 2>/dev/null || "${DAQ:-target/debug/daq}" rig check "$OUT"
