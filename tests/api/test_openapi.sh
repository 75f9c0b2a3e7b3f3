#!/bin/sh
# docs/openapi.yaml checked: linted by Redocly's CLI (@redocly/cli, the version
# locked in tests/api/package-lock.json, installed with `npm ci` when missing;
# rules in tests/api/redocly.yaml, warnings count), then compared with the
# server both ways by tests/api/routes.mjs: every route of api/server.c's table
# is in the spec with its methods, and every path of the spec is answered by a
# running torsiond (OPTIONS, its Allow header) with the spec's methods.
# Needs node and npm (scripts/deps.sh check). Run from the repository's root.
. tests/cli/lib.sh
D=${TORSIOND:-build/torsiond}

if command -v node >/dev/null 2>&1 && command -v npm >/dev/null 2>&1; then ok; else
    bad "node/npm missing: install the Debian packages nodejs npm (scripts/deps.sh check as root)"
    finish; exit 1
fi

want=$(node -p "require('./tests/api/package-lock.json').packages['node_modules/@redocly/cli'].version")
have=$(node -p "require('./tests/api/node_modules/@redocly/cli/package.json').version" 2>/dev/null || true)
if [ "$have" != "$want" ]; then
    echo "test_openapi: installing @redocly/cli $want (npm ci in tests/api)" >&2
    (cd tests/api && npm ci --no-audit --no-fund >&2) && ok ||
        { bad "npm ci failed in tests/api (is registry.npmjs.org reachable?)"; finish; exit 1; }
fi

# the lint: errors and warnings both fail (recommended-strict)
if tests/api/node_modules/.bin/redocly lint --config tests/api/redocly.yaml --format=stylish \
    docs/openapi.yaml >"$tmp/lint" 2>&1; then
    ok; grep -E 'validated in|valid' "$tmp/lint" | tail -1
else
    bad "redocly lint docs/openapi.yaml:"; cat "$tmp/lint"
fi

# the routes, both ways, against the real daemon
"$D" --port 0 --db "$tmp/t.db" 2>"$tmp/log" &
pid=$!
if wait_ready "$tmp/log"; then
    ok
    node tests/api/routes.mjs "$base" api/server.c docs/openapi.yaml && ok || bad "routes and spec differ (above)"
else
    bad "torsiond did not become ready: $not_ready"
fi
kill "$pid" 2>/dev/null; wait "$pid" 2>/dev/null
finish
