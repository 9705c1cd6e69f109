#!/bin/sh
# Copy the player's two run-time libraries from npm into player/vendor (committed, so that
# `skingim view` needs no npm and the page loads nothing from elsewhere):
#   xz-decompress 0.2.3 (MIT; xz-embedded, public domain): the container's lzma members are .xz streams
#   draco3d 1.5.9 (Apache-2.0): the "draco-index" faces of connectivity "original"
# Run from anywhere: sh player/tools/vendor.sh
set -eu
cd "$(dirname "$0")/.."
npm install --no-audit --no-fund --no-save xz-decompress@0.2.3 draco3d@1.5.9 >/dev/null
mkdir -p vendor
cp node_modules/xz-decompress/dist/package/xz-decompress.min.js vendor/xz-decompress.min.js
cp node_modules/draco3d/draco_decoder_nodejs.js vendor/draco_decoder.js
cp node_modules/draco3d/draco_decoder.wasm vendor/draco_decoder.wasm
{
  echo "xz-decompress 0.2.3 (MIT, https://www.npmjs.com/package/xz-decompress): xz-decompress.min.js"
  echo "draco3d 1.5.9 (Apache-2.0, https://www.npmjs.com/package/draco3d): draco_decoder.js, draco_decoder.wasm"
} > vendor/VERSIONS.txt
echo "vendored into $(pwd)/vendor"
