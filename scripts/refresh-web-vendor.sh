#!/usr/bin/env bash
# Refreshes the web page's JavaScript libraries in crates/puma-web/assets/vendor from the npm
# registry, at the versions pinned below (change them here, run this, look at the page, commit).
# The 3D view's libraries (three.js, its OrbitControls, urdf-loader) are bundled by esbuild into
# one minified module of only what scripts/web-vendor-entry.js names; uPlot's own minified build
# is kept as it comes. Each library's licence is kept; VERSIONS records what came from where.
# Needs npm, node and tar (the page itself needs no build step: the output is committed).
set -euo pipefail
cd "$(dirname "$0")/.."

THREE=0.188.0
URDF_LOADER=0.13.1
UPLOT=1.6.32
ESBUILD=0.28.2

vendor=crates/puma-web/assets/vendor
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

fetch() { # package version -> $work/<package>/package
    (cd "$work" && npm pack --silent "$1@$2" >/dev/null)
    mkdir -p "$work/$1"
    tar xzf "$work/$1-$2.tgz" -C "$work/$1"
}
fetch three "$THREE"
fetch urdf-loader "$URDF_LOADER"
fetch uplot "$UPLOT"

rm -rf "$vendor"
copy() { # package path-in-package
    mkdir -p "$vendor/$1/$(dirname "$2")"
    cp "$work/$1/package/$2" "$vendor/$1/$2"
}
# The bundle: the packages where esbuild resolves them, the entry beside them. urdf-loader's
# mesh loaders (STL, Collada) come along: it refers to them; the arm's URDF has no meshes.
mkdir -p "$work/node_modules"
ln -s "$work/three/package" "$work/node_modules/three"
ln -s "$work/urdf-loader/package" "$work/node_modules/urdf-loader"
cp scripts/web-vendor-entry.js "$work/entry.js"
mkdir -p "$vendor"
(cd "$work" && npx --yes "esbuild@$ESBUILD" entry.js --bundle --format=esm --minify \
    --legal-comments=eof --outfile=view3d-libs.min.js)
cp "$work/view3d-libs.min.js" "$vendor/view3d-libs.min.js"
copy three LICENSE
# The npm package of urdf-loader carries no licence file; its package.json says Apache-2.0
# (the project's LICENSE: "Copyright 2019 California Institute of Technology").
mkdir -p "$vendor/urdf-loader"
{
    echo "urdf-loader $URDF_LOADER (https://github.com/gkjohnson/urdf-loaders), licence: Apache-2.0"
    echo "Copyright 2019 California Institute of Technology"
    echo
    cat /usr/share/common-licenses/Apache-2.0
} > "$vendor/urdf-loader/LICENSE"
copy uplot LICENSE
copy uplot dist/uPlot.iife.min.js
copy uplot dist/uPlot.min.css

{
    echo "Vendored from the npm registry by scripts/refresh-web-vendor.sh:"
    for p in "three $THREE" "urdf-loader $URDF_LOADER" "uplot $UPLOT"; do
        set -- $p
        integrity=$(npm view "$1@$2" dist.integrity)
        echo "$1 $2 $(node -p "require('$work/$1/package/package.json').license") $integrity"
    done
    echo "view3d-libs.min.js: three and urdf-loader above, bundled by esbuild $ESBUILD from scripts/web-vendor-entry.js"
    echo "  sha256 $(sha256sum "$vendor/view3d-libs.min.js" | cut -d' ' -f1)"
} > "$vendor/VERSIONS"
echo "refreshed $vendor:"
cat "$vendor/VERSIONS"
