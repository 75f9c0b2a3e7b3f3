#!/bin/sh
# Assembles the operator dashboard into build/web/ (served by
# `torsiond --static-dir build/web`): web/index.html, app.js, style.css and
# uPlot's dist files from npm (installed from web/package-lock.json with
# `npm ci` when web/node_modules is missing). Usage: scripts/web.sh [OUTDIR]
set -eu

root=$(cd "$(dirname "$0")/.." && pwd)
web="$root/web"
out="${1:-$root/build/web}"

die() { printf 'web.sh: %s\n' "$*" >&2; exit 1; }

if [ ! -f "$web/node_modules/uplot/dist/uPlot.iife.min.js" ]; then
    command -v npm >/dev/null 2>&1 ||
        die "npm is missing: install Node.js and npm (Debian: apt-get install nodejs npm, or scripts/deps.sh), then rerun"
    printf 'web.sh: installing the dashboard dependencies (npm ci in web/)\n' >&2
    (cd "$web" && npm ci --no-audit --no-fund) || die "npm ci failed in $web"
fi

dist="$web/node_modules/uplot/dist"
for f in uPlot.iife.min.js uPlot.min.css; do
    [ -f "$dist/$f" ] || die "$dist/$f is missing: remove $web/node_modules and rerun"
done

mkdir -p "$out"
tmp=$(mktemp -d "$out/.tmp.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
trap 'exit 1' INT TERM
cp "$web/index.html" "$web/app.js" "$web/style.css" "$tmp/"
cp "$dist/uPlot.iife.min.js" "$dist/uPlot.min.css" "$tmp/"
chmod 644 "$tmp"/*
for f in index.html app.js style.css uPlot.iife.min.js uPlot.min.css; do
    mv -f "$tmp/$f" "$out/$f"
done
printf 'web.sh: dashboard in %s\n' "$out" >&2
