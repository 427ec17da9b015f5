#!/usr/bin/env bash
# The test command: set-up (cached after the first run), then every test of the workspace
# in the one optimised `ci` profile, so the world is compiled once.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
bash scripts/setup.sh
cargo test --profile ci --workspace
