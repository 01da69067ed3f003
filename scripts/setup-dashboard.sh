#!/usr/bin/env bash
# Installs what `cargo xtask site` needs beyond cargo, each skipped when
# already there: the wasm32 target, and binaryen 132's wasm-opt from npm
# (Debian's binaryen 108 breaks wasm-bindgen's externref table: the page
# then fails to hydrate). wasm-bindgen itself is a library of the xtask
# crate, at exactly the version in Cargo.lock, so no CLI is installed.
# Developers who want `cargo leptos watch` install cargo-leptos 0.3.8 and
# the wasm-bindgen CLI of that version themselves (docs/development.md).
set -euo pipefail
cd "$(dirname "$0")/.."
if ! rustup target list --installed | grep -qx wasm32-unknown-unknown; then
  rustup target add wasm32-unknown-unknown
else
  echo "wasm32-unknown-unknown already installed"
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
