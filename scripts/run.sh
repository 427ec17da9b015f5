#!/usr/bin/env bash
# The main job on the embedded default (no network, no API key): one CMAR object-search
# episode in the fixture house, drawn to episode.png. Any `cmar` arguments may be given
# instead, e.g. `bash scripts/run.sh episode --target sock --seed 1 --executor zenoh`.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
if [ "$#" -eq 0 ]; then
  set -- episode --planner cmar --target fork --seed 2 --render episode.png
fi
cargo run --profile ci --quiet -- "$@"
