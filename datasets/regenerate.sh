#!/usr/bin/env bash
# Regenerates every archived dataset from datasets/MANIFEST.toml's commands (same
# seeds, virtual rig), writes them into datasets/<file> (named after the identify or
# validate tool that reads them: friction.mcap is the friction-map experiment), and
# prints their SHA-256 for the manifest. `daq` must be built: cargo build -p daq
# (debug and release give the same bits). Usage: datasets/regenerate.sh [DAQ_BINARY]
set -euo pipefail
cd "$(dirname "$0")/.."
DAQ=${1:-target/debug/daq}
# One line per dataset: the file, then the command's arguments after `daq`.
python3 - <<'PY' > /tmp/deha-regenerate.$$
import tomllib
for d in tomllib.load(open("datasets/MANIFEST.toml", "rb"))["dataset"]:
    assert d["command"][0] == "daq", d["file"]
    print(d["file"], *d["command"][1:])
PY
while read -r file args; do
  rm -f "datasets/$file"
  # shellcheck disable=SC2086 # the manifest's arguments hold no spaces
  "$DAQ" $args --out "datasets/$file"
done < /tmp/deha-regenerate.$$
rm -f /tmp/deha-regenerate.$$
sha256sum datasets/*.mcap
