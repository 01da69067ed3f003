#!/usr/bin/env bash
# Sets up what the tests need and runs all of them. Safe to run again: every
# setup step is skipped when already done.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TERM_COLOR="${CARGO_TERM_COLOR:-never}"

step() { printf '\n== %s (%s)\n' "$*" "$(date -u +%H:%M:%S)"; }

# Every skipped test says so in one line, here: the Rust and Python tests
# append to this file (the test harness hides what passing tests print),
# the lines that libtest, unittest and node print for ignored or skipped
# tests are added below. Under CI (CI set) any skip fails the run: the
# tests themselves fail then, and the end of this script checks again.
export MARS_SKIP_LOG="$(mktemp)"
under_ci() { case "${CI:-}" in ""|0|false) return 1 ;; *) return 0 ;; esac; }
# Adds the skip lines of a test run's output (the file $1) to the log.
collect_skips() {
  grep -E '^test .* \.\.\. ignored' "$1" | sed 's/^/SKIPPED (ignored by libtest) /' >>"$MARS_SKIP_LOG" || true
  grep -E '\.\.\. skipped ' "$1" | sed 's/^/SKIPPED (unittest) /' >>"$MARS_SKIP_LOG" || true
  grep -E '^# (skipped|todo) [1-9]|# (SKIP|TODO)\b' "$1" | sed 's/^/SKIPPED (node --test) /' >>"$MARS_SKIP_LOG" || true
}
# Runs a test command, its output shown and kept for collect_skips.
run_tests() {
  local out
  out="$(mktemp)"
  set +e
  "$@" 2>&1 | tee "$out"
  local rc="${PIPESTATUS[0]}"
  set -e
  collect_skips "$out"
  rm -f "$out"
  return "$rc"
}

step "toolchain"
rustc --version
if ! rustup target list --installed | grep -qx wasm32-unknown-unknown; then
  rustup target add wasm32-unknown-unknown
else
  echo "wasm32-unknown-unknown already installed"
fi

step "test photos (Debian's darknet package: /usr/share/darknet/data)"
if [ ! -f /usr/share/darknet/data/person.jpg ]; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends darknet
else
  echo "darknet sample photos already installed"
fi

step "PostgreSQL (Debian's postgresql, a cluster on localhost, role and database mars_test)"
if ! command -v pg_ctlcluster >/dev/null || ! ls /usr/lib/postgresql/*/bin/postgres >/dev/null 2>&1; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends postgresql
else
  echo "postgresql already installed"
fi
PG_VERSION="$(ls /usr/lib/postgresql | sort -n | tail -1)"
if ! pg_lsclusters -h | grep -q "^$PG_VERSION main"; then
  pg_createcluster "$PG_VERSION" main
fi
if ! pg_lsclusters -h | grep "^$PG_VERSION main" | grep -q online; then
  pg_ctlcluster "$PG_VERSION" main start
fi
su postgres -c "psql -q -v ON_ERROR_STOP=1" <<'SQL'
DO $$ BEGIN
  IF NOT EXISTS (SELECT FROM pg_roles WHERE rolname = 'mars') THEN
    CREATE ROLE mars LOGIN PASSWORD 'mars' CREATEDB;
  END IF;
END $$;
SQL
# The queue tests make one database each (named marsq...); drop those of earlier runs.
for db in $(su postgres -c "psql -tAc \"SELECT datname FROM pg_database WHERE starts_with(datname, 'marsq')\""); do
  su postgres -c "dropdb --if-exists '$db'"
done
if ! su postgres -c "psql -tAc \"SELECT 1 FROM pg_database WHERE datname = 'mars_test'\"" | grep -q 1; then
  su postgres -c "createdb -O mars mars_test"
fi
export MARS_TEST_POSTGRES="postgres://mars:mars@localhost/mars_test"
export MARS_REQUIRE_POSTGRES=1

step "alert sinks (Debian's mosquitto MQTT broker and aiosmtpd mail sink; the tests start their own on loopback)"
sinks_missing=()
[ -x /usr/sbin/mosquitto ] && command -v mosquitto_passwd >/dev/null || sinks_missing+=(mosquitto)
/usr/bin/python3 -c 'import aiosmtpd' 2>/dev/null || sinks_missing+=(python3-aiosmtpd)
if [ "${#sinks_missing[@]}" -gt 0 ]; then
  echo "installing from Debian: ${sinks_missing[*]}"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${sinks_missing[@]}"
else
  echo "mosquitto and aiosmtpd already installed"
fi
# Debian starts a system-wide broker on port 1883 on install; the tests need none.
if command -v systemctl >/dev/null && systemctl is-active --quiet mosquitto 2>/dev/null; then
  systemctl stop mosquitto || true
fi
export MARS_REQUIRE_MQTT=1 MARS_REQUIRE_SMTP=1

step "models (ONNX Runtime, YOLOv3-tiny converted from Darknet, the classifier, pose and detectors converted from TFLite), in the background until the tests"
# Mostly downloads and one core: they overlap the lint below.
models_log="$(mktemp)"
./scripts/setup-models.sh --fall --test-encoder > "$models_log" 2>&1 &
models=$!
echo "preparing (log: $models_log)"
export MARS_REQUIRE_MODELS=1

step "dashboard build tools (the wasm32 target, binaryen's wasm-opt from npm)"
./scripts/setup-dashboard.sh

step "release build (cargo xtask release: mars-app as optimised wasm, its JavaScript by wasm-bindgen's library, wasm-opt, the CSS, and the release mars carrying them, as ./scripts/start.sh builds it), in the background until the first-run test"
# Its own build profiles, so it runs beside the lint and test builds below
# and fills the cores where they leave one idle (the task's binary is built
# first and run directly: a running `cargo run` would hold the lock of the
# lint's build folder).
cargo build --locked --quiet --package xtask
release_log="$(mktemp)"
./target/debug/xtask release > "$release_log" 2>&1 &
release=$!
echo "building (log: $release_log)"

step "browser tests' parts (Debian's Chromium and a font; Node.js and npm as the machine has them; playwright-core and axe-core from npm)"
# Each part on its own check, and only what is missing: a machine image may
# ship Node.js with npm from another package source, with which Debian's npm
# conflicts ("held broken packages"), so Chromium never pulls Node.js along.
apt_missing=()
command -v chromium >/dev/null || apt_missing+=(chromium)
[ -f /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf ] || apt_missing+=(fonts-dejavu-core)
command -v node >/dev/null || apt_missing+=(nodejs)
command -v npm >/dev/null || apt_missing+=(npm)
if [ "${#apt_missing[@]}" -gt 0 ]; then
  echo "installing from Debian: ${apt_missing[*]}"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${apt_missing[@]}"
else
  echo "chromium, its font, node and npm already installed"
fi
chromium --version
echo "node $(node --version), npm $(npm --version)"
if ! cmp -s end2end/package-lock.json end2end/node_modules/.mars-installed-lock 2>/dev/null; then
  (cd end2end && npm ci --no-audit --no-fund && cp package-lock.json node_modules/.mars-installed-lock)
else
  echo "end2end/node_modules up to date"
fi

step "format"
cargo fmt --all -- --check

step "imports (scripts/imports.py: no module imports from a floor of mars-core above its own, no file-level import cycle)"
python3 scripts/imports.py --check core --layers core/layers.txt
python3 scripts/imports.py --check

step "lint (host, all targets)"
cargo clippy --workspace --all-targets --locked -- -D warnings
# The opt-in live model test is no target of `cargo test` (test = false).
cargo clippy -p mars-server --test llm_live --locked -- -D warnings

step "mars-core and mars-wire for wasm32 (no I/O, no async runtime; cargo xtask below compiles them for the browser)"
cargo clippy -p mars-core -p mars-wire --target wasm32-unknown-unknown --locked -- -D warnings
cargo clippy -p mars-app --features hydrate --target wasm32-unknown-unknown --locked -- -D warnings

step "models: waiting for the preparation begun above"
if ! wait "$models"; then
  cat "$models_log" >&2
  echo "test: preparing the models failed (above)" >&2
  exit 1
fi
cat "$models_log"
rm -f "$models_log"

step "tests (unit, integration, property, CLI, perception on real photos, queue on SQLite and PostgreSQL; benches run once as smoke tests)"
run_tests cargo test --workspace --all-targets --locked

step "doc tests"
run_tests cargo test --workspace --doc --locked

step "Python robot client (clients/python, the standard library only) against a real mars serve"
command -v python3 >/dev/null || { apt-get update -qq && apt-get install -y -qq python3; }
(cd clients/python && MARS_BIN=../../target/debug/mars run_tests python3 -m unittest -v test_mars_robot)

step "release build: waiting for the build begun above"
if ! wait "$release"; then
  cat "$release_log" >&2
  echo "test: the release build failed (above)" >&2
  exit 1
fi
tail -n 5 "$release_log"
rm -f "$release_log"
for f in target/site/pkg/mars.wasm target/site/pkg/mars.js target/site/pkg/mars.css; do
  echo "$f: $(stat -c %s "$f") bytes, $(gzip -9 -c "$f" | wc -c) gzipped"
done
echo "target/release/mars: $(stat -c %s target/release/mars) bytes"

step "first run (end2end/first-run/: ./scripts/start.sh without a terminal, the administrator from the environment, a fresh data folder, Ctrl+C, a second start)"
(cd end2end && run_tests npm run test:start)

step "browser tests (end2end/: Playwright on headless Chromium against the release mars, copied alone into an empty folder, and the release mars-sim as the robot)"
LONE="$(mktemp -d)"
cp target/release/mars "$LONE/mars"
SIM="$PWD/target/release/mars-sim"
(cd end2end && MARS_BIN="$LONE/mars" MARS_SIM_BIN="$SIM" MARS_SITE=embedded run_tests npm test)
rm -rf "$LONE"
echo "screenshots in end2end/artifacts/"

step "skipped tests"
if [ -s "$MARS_SKIP_LOG" ]; then
  sort -u "$MARS_SKIP_LOG"
  if under_ci; then
    echo "test: under CI a skipped test is a failure (above)" >&2
    exit 1
  fi
else
  echo "none"
fi
rm -f "$MARS_SKIP_LOG"
