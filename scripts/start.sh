#!/usr/bin/env bash
# Sets up MARS with the embedded defaults and starts it: prepares the models
# while it builds the dashboard and the release `mars` that carries it (cargo
# xtask release), on the first run asks for
# the administrator's name and password (when run from a terminal), shows
# the analysis of the doorway fixture, then serves the dashboard and the
# caregiver and robot APIs on http://127.0.0.1:8080 with the data in
# data/mars.db (SQLite). Stop with Ctrl+C.
set -euo pipefail
cd "$(dirname "$0")/.."
# The models are fetched and converted (mostly downloads and one core) while
# the dashboard and the server build (mostly the cores).
models_log="$(mktemp)"
echo "start: preparing the models in the background (log: $models_log)"
./scripts/setup-models.sh > "$models_log" 2>&1 &
models=$!
./scripts/setup-dashboard.sh
cargo xtask release
if ! wait "$models"; then
  cat "$models_log" >&2
  echo "start: preparing the models failed (above); run ./scripts/setup-models.sh to retry" >&2
  exit 1
fi
cat "$models_log"
rm -f "$models_log"
if [ ! -f data/mars.db ] && [ -t 0 ]; then
  until
    read -r -p "Administrator user name: " admin
    read -r -s -p "Password (at least 10 characters): " pass; echo
    MARS_ADMIN_PASSWORD="$pass" ./target/release/mars create-admin --database sqlite://data/mars.db "$admin"
  do :; done
fi
./target/release/mars analyze tests/fixtures/doorway-blocked-by-chair.json --profile wheelchair --summary
echo "mars: the dashboard is at http://127.0.0.1:8080/"
exec ./target/release/mars serve --database sqlite://data/mars.db --listen 127.0.0.1:8080 "$@"
