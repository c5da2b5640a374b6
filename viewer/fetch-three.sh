#!/usr/bin/env bash
# Brings three.js into viewer/vendor/three/ from the npm registry at a pinned
# version, with its licence. The tarball's sha256 is pinned here and every
# kept file's sha256 is recorded in viewer/vendor/three/SHA256SUMS (committed
# with the files), so a re-fetch proves the committed files are the
# registry's, byte for byte. The files are committed so that
# `cargo run --release` needs no extra step; run this only to check them
# against the registry or to change version (set VERSION and
# TARBALL_SHA256, delete vendor/three/SHA256SUMS, run, review, commit).
#
#   viewer/fetch-three.sh           fetch, check the tarball, replace the files, check them
#   viewer/fetch-three.sh --check   only check the committed files against SHA256SUMS (offline)
set -euo pipefail
cd "$(dirname "$0")"

VERSION=0.180.0
TARBALL_SHA256=ad66d724565ee29a2467277fa84daa5ed0211d6b8d446e9ef29f6bae0cd14144
# The files the viewer uses, as laid out in the package (relative imports
# between them, e.g. GLTFLoader -> ../utils/BufferGeometryUtils.js, keep working).
FILES=(
  LICENSE
  build/three.core.min.js
  build/three.module.min.js
  examples/jsm/controls/OrbitControls.js
  examples/jsm/math/ConvexHull.js
  examples/jsm/loaders/GLTFLoader.js
  examples/jsm/utils/BufferGeometryUtils.js
)
dest=vendor/three

check() {
  (cd "$dest" && sha256sum --quiet --strict -c SHA256SUMS)
  # SHA256SUMS lists exactly FILES: nothing unchecked is served.
  local listed
  listed="$(cut -d' ' -f3- "$dest/SHA256SUMS" | sort)"
  if [ "$listed" != "$(printf '%s\n' "${FILES[@]}" | sort)" ]; then
    echo "viewer/$dest/SHA256SUMS does not list exactly the kept files" >&2
    exit 1
  fi
  echo "three.js $VERSION: ${#FILES[@]} files match viewer/$dest/SHA256SUMS"
}

if [ "${1:-}" = "--check" ]; then
  check
  exit 0
fi

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
(cd "$work" && npm pack --silent "three@$VERSION" >/dev/null)
echo "$TARBALL_SHA256  $work/three-$VERSION.tgz" | sha256sum --quiet --strict -c -
tar -xzf "$work/three-$VERSION.tgz" -C "$work"

fresh=0
[ -f "$dest/SHA256SUMS" ] || fresh=1
mkdir -p "$dest"
find "$dest" -type f ! -name SHA256SUMS -delete
for f in "${FILES[@]}"; do
  mkdir -p "$dest/$(dirname "$f")"
  cp "$work/package/$f" "$dest/$f"
done
if [ "$fresh" = 1 ]; then
  # First fetch of this version: record the checksums.
  (cd "$dest" && sha256sum "${FILES[@]}") >"$dest/SHA256SUMS"
fi
check
