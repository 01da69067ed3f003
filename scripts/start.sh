#!/usr/bin/env bash
# Builds MARS with the embedded defaults and runs it. Until the dashboard
# lands (issues 4 and 5) this prepares the models, builds the `mars` binary
# and analyses the doorway fixture, printing the ranked risks and the
# proposed plan. `./target/release/mars analyze PHOTO.jpg` then works too.
set -euo pipefail
cd "$(dirname "$0")/.."
./scripts/setup-models.sh
cargo build --release --locked -p mars-server
exec ./target/release/mars analyze tests/fixtures/doorway-blocked-by-chair.json --profile wheelchair --summary "$@"
