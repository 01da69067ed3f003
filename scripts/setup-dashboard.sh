#!/usr/bin/env bash
# Installs the tools that build the dashboard, each skipped when the right
# version is already there: the wasm32 target, cargo-leptos 0.3.8 (newer
# ones need a newer rustc; built with no_downloads, so it fetches nothing
# at build time) and the wasm-bindgen CLI of exactly the version in
# Cargo.lock; and binaryen 132's wasm-opt from npm, which `cargo leptos
# build --release` runs on the wasm (Debian's binaryen 108 breaks
# wasm-bindgen's externref table: the page then fails to hydrate). Put
# `$HOME/.cache/mars/binaryen/node_modules/.bin` first on PATH to use it.
# A cold machine spends about 20 minutes here, once.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! rustup target list --installed | grep -qx wasm32-unknown-unknown; then
  rustup target add wasm32-unknown-unknown
fi
if [ "$(cargo leptos --version 2>/dev/null)" != "cargo-leptos 0.3.8" ]; then
  cargo install cargo-leptos --version 0.3.8 --locked --features no_downloads
else
  echo "cargo-leptos 0.3.8 already installed"
fi
WB="$(awk '/^name = "wasm-bindgen"$/ { getline; gsub(/version = |"/, ""); print; exit }' Cargo.lock)"
if [ "$(wasm-bindgen --version 2>/dev/null)" != "wasm-bindgen $WB" ]; then
  # With --locked this version's lock file names a yanked dependency.
  cargo install wasm-bindgen-cli --version "$WB"
else
  echo "wasm-bindgen $WB already installed"
fi
BINARYEN="$HOME/.cache/mars/binaryen"
if [ "$("$BINARYEN/node_modules/.bin/wasm-opt" --version 2>/dev/null)" != "wasm-opt version 132 (version_132)" ]; then
  # Only what is missing: Debian's npm conflicts with a Node.js that the
  # machine image brings from another package source.
  missing=()
  command -v node >/dev/null || missing+=(nodejs)
  command -v npm >/dev/null || missing+=(npm)
  if [ "${#missing[@]}" -gt 0 ]; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
  fi
  mkdir -p "$BINARYEN"
  (cd "$BINARYEN" && npm install --no-audit --no-fund --no-save binaryen@132.0.0)
else
  echo "wasm-opt 132 already installed in $BINARYEN"
fi
