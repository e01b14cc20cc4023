#!/usr/bin/env bash
# CI's web check (called by .ci/run after the tests): installs headless Chromium from Debian's
# packages, builds the web example, prints the native check's line (same example, scene, size and
# settings, on lavapipe) and then the browser's, and fails on the browser's FAIL or timeout.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v chromium-headless-shell >/dev/null && ! command -v chromium >/dev/null; then
  apt-get update -q
  # SwiftShader, its WebGPU adapter without a GPU, comes with it (chromium-common).
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium-headless-shell
fi
target_dir="${CARGO_TARGET_DIR:-$PWD/target}"
# wasm-bindgen's CLI is kept beside the build cache, so CI installs it once.
export TRACED_GI_TOOLS="${TRACED_GI_TOOLS:-$(dirname "$target_dir")/tools}"
web/build.sh

# Informational (the browser's verdict is what fails CI); bounded like the browser's.
echo "native: $(timeout 600 cargo run --quiet --example cornell_box -- --headless --check 2>/dev/null | grep TRACED_GI_CHECK)"
python3 web/check.py --timeout 600 --screenshot "$target_dir/web_check.png"
