#!/usr/bin/env bash
# Sets up MARS with the embedded defaults and starts it: prepares the models
# while it builds the dashboard and the release `mars` that carries it (cargo
# xtask release), on the first run creates the administrator, shows the
# analysis of the doorway fixture, then serves the dashboard and the
# caregiver and robot APIs on http://127.0.0.1:8080 with the data in
# data/mars.db (SQLite). Stop with Ctrl+C.
#
# The administrator: asked for when run from a terminal, else taken from
# MARS_ADMIN_NAME and MARS_ADMIN_PASSWORD (created only while the database
# has no account). Also read: MARS_DATA_DIR (the folder of mars.db, default
# data) and MARS_LISTEN (the address, default 127.0.0.1:8080; port 0 lets the
# system pick one, and the server says which). Further arguments go to
# `mars serve`.
set -euo pipefail
cd "$(dirname "$0")/.."
data="${MARS_DATA_DIR:-data}"
database="sqlite://$data/mars.db"
listen="${MARS_LISTEN:-127.0.0.1:8080}"
fail() { echo "start: $*" >&2; exit 1; }

# Told before the build, not a quarter of an hour into it.
if [ -n "${MARS_ADMIN_NAME:-}" ]; then
  [ -n "${MARS_ADMIN_PASSWORD:-}" ] || fail "MARS_ADMIN_NAME is set but MARS_ADMIN_PASSWORD is not: set both for the administrator"
elif [ ! -f "$data/mars.db" ] && [ ! -t 0 ]; then
  fail "no administrator yet and no terminal to ask in: set MARS_ADMIN_NAME and MARS_ADMIN_PASSWORD (at least 10 characters), or run ./scripts/start.sh from a terminal"
fi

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
  fail "preparing the models failed (above); run ./scripts/setup-models.sh to retry"
fi
cat "$models_log"
rm -f "$models_log"

mars=./target/release/mars
if [ -n "${MARS_ADMIN_NAME:-}" ]; then
  "$mars" create-admin --if-no-accounts --database "$database" "$MARS_ADMIN_NAME"
elif [ ! -f "$data/mars.db" ]; then
  until
    read -r -p "Administrator user name: " admin
    read -r -s -p "Password (at least 10 characters): " pass; echo
    MARS_ADMIN_PASSWORD="$pass" "$mars" create-admin --if-no-accounts --database "$database" "$admin"
  do :; done
fi
"$mars" analyze tests/fixtures/doorway-blocked-by-chair.json --profile wheelchair --summary
unset MARS_ADMIN_PASSWORD
exec "$mars" serve --database "$database" --listen "$listen" "$@"
