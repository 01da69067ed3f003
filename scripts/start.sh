#!/usr/bin/env bash
# Sets up MARS with the embedded defaults and starts it: prepares the models,
# builds `mars`, shows the analysis of the doorway fixture, then serves the
# robot API on 127.0.0.1:8080 with its data in data/mars.db (SQLite).
# The caregiver dashboard arrives with issue 5. Stop with Ctrl+C.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup-models.sh
cargo build --release --locked -p mars-server
./target/release/mars analyze tests/fixtures/doorway-blocked-by-chair.json --profile wheelchair --summary
exec ./target/release/mars serve --database sqlite://data/mars.db --listen 127.0.0.1:8080 "$@"
