#!/usr/bin/env bash
# Refreshes the web page's JavaScript libraries in crates/puma-web/assets/vendor from the npm
# registry, at the versions pinned below (change them here, run this, look at the page, commit).
# Only the files the page loads are kept, each library with its licence; VERSIONS records what
# came from where. Needs npm and tar.
set -euo pipefail
cd "$(dirname "$0")/.."

THREE=0.188.0
URDF_LOADER=0.13.1
UPLOT=1.6.32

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
copy three LICENSE
copy three build/three.module.js
copy three build/three.core.js
copy three examples/jsm/controls/OrbitControls.js
# urdf-loader imports these loaders (for meshes; the arm's URDF has none, but the module
# graph must resolve).
copy three examples/jsm/loaders/STLLoader.js
copy three examples/jsm/loaders/ColladaLoader.js
copy three examples/jsm/loaders/TGALoader.js
copy three examples/jsm/loaders/collada/ColladaParser.js
copy three examples/jsm/loaders/collada/ColladaComposer.js
copy urdf-loader src/URDFLoader.js
copy urdf-loader src/URDFClasses.js
# The npm package of urdf-loader carries no licence file; its package.json says Apache-2.0
# (the project's LICENSE: "Copyright 2019 California Institute of Technology").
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
} > "$vendor/VERSIONS"
echo "refreshed $vendor:"
cat "$vendor/VERSIONS"
