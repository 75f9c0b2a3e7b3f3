#!/bin/sh
# The npm packages, exactly as locked (web: uPlot; tests/web: playwright-core;
# tests/api: @redocly/cli), installed with `npm ci` where the installed
# version differs from the lock. `make check` runs this in the background
# while it compiles, so that the downloads overlap the build; each test still
# checks its own package and installs it itself if this did not (for example
# when the registry was unreachable here), so a failure here is reported by
# the test that needs the package. Run from the repository's root.
set -u
command -v node >/dev/null 2>&1 && command -v npm >/dev/null 2>&1 || {
    echo "npm-ci: node/npm missing (scripts/deps.sh check installs them)"; exit 1; }
rc=0
for spec in web:uplot tests/web:playwright-core tests/api:@redocly/cli; do
    dir=${spec%%:*} pkg=${spec#*:}
    want=$(node -p "require('./$dir/package-lock.json').packages['node_modules/$pkg'].version")
    have=$(node -p "require('./$dir/node_modules/$pkg/package.json').version" 2>/dev/null || true)
    [ "$have" = "$want" ] && continue
    echo "npm-ci: installing $pkg $want in $dir"
    (cd "$dir" && npm ci --no-audit --no-fund) || { echo "npm-ci: npm ci failed in $dir"; rc=1; }
done
exit $rc
