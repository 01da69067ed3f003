#!/usr/bin/env bash
# Sets up what the tests need and runs all of them. Safe to run again: every
# setup step is skipped when already done.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TERM_COLOR="${CARGO_TERM_COLOR:-never}"

step() { printf '\n== %s\n' "$*"; }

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

step "models (ONNX Runtime, YOLOv3-tiny converted from Darknet)"
./scripts/setup-models.sh --fall --test-encoder
export MARS_REQUIRE_MODELS=1

step "format"
cargo fmt --all -- --check

step "lint (host, all targets)"
cargo clippy --workspace --all-targets --locked -- -D warnings

step "mars-core builds for wasm32 (no I/O, no async runtime)"
cargo clippy -p mars-core --target wasm32-unknown-unknown --locked -- -D warnings
cargo build -p mars-core --target wasm32-unknown-unknown --locked

step "tests (unit, integration, property, CLI, perception on real photos; benches run once as smoke tests)"
cargo test --workspace --all-targets --locked
