#!/usr/bin/env bash
# The test command: set-up (cached after the first run), then every test of the workspace
# in the one optimised `ci` profile, so the world is compiled once, then the pybullet
# bridge's tests (golden bytes against the Rust side, the simulator, the tick protocol, an
# episode through zenoh, agreement with the headless sim, a bridge killed mid-episode),
# and the `cmar` Python package's codec against every golden payload of the Rust one.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
cargo test --profile ci --workspace
venv="${CMAR_VENV:-.venv}"
"$venv/bin/python" -m pytest -q sim_bridge/pybullet/tests
"$venv/bin/python" -m pytest -q python/tests
