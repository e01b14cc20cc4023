#!/usr/bin/env bash
# Builds the web example (examples/cornell_box.rs for wasm32 with Bevy's WebGPU backend) into
# web/pkg, bound for the page by wasm-bindgen. Serve it with `python3 -m http.server -d web 8000`
# and open http://localhost:8000 in a browser with WebGPU; `python3 web/check.py` checks it in
# headless Chromium.
set -euo pipefail
cd "$(dirname "$0")/.."

rustup target add wasm32-unknown-unknown >/dev/null 2>&1 || true
target_dir="${CARGO_TARGET_DIR:-$PWD/target}"
# wasm-bindgen's CLI must be the version Cargo.lock has; installed once next to the builds.
tools="${TRACED_GI_TOOLS:-$target_dir/tools}"
version=$(awk '/^name = "wasm-bindgen"$/ { getline; gsub(/version = |"/, ""); print; exit }' Cargo.lock)
bindgen="$tools/bin/wasm-bindgen"
if ! [ -x "$bindgen" ] || [ "$("$bindgen" --version)" != "wasm-bindgen $version" ]; then
  echo "installing wasm-bindgen-cli $version into $tools"
  # Not --locked: its lock file names a yanked dependency (../shared/notes/web.md).
  cargo install --quiet --root "$tools" wasm-bindgen-cli --version "$version"
fi

# The dev profile: dependencies at opt-level 2 already (Cargo.toml), and it shares nothing with
# the native builds anyway.
cargo build --example cornell_box --target wasm32-unknown-unknown
"$bindgen" --target web --no-typescript --out-dir web/pkg --out-name cornell_box \
  "$target_dir/wasm32-unknown-unknown/debug/examples/cornell_box.wasm"
echo "web/pkg: $(du -sh web/pkg | cut -f1)"
