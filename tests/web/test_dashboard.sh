#!/bin/sh
# End-to-end browser test of the operator dashboard: starts the real torsiond
# (free port, temporary database, a rw and a ro token, --speed 4, the
# dashboard from build/web) and drives the page in Debian's Chromium with
# playwright-core (tests/web/dashboard.mjs): load without errors, live status
# from the stream, live charts, setpoints with good, read-only and unknown
# tokens and an out-of-range value, history, the event log, and the
# stalled/disconnected states when the daemon stops and dies; the Spectrum and
# Fatigue panels and their stored history (tests/web/cm.mjs), with a second daemon started with
# condition_monitoring = false for their "off" state.
#
# Needs node + npm (playwright-core is installed from tests/web/package-lock.json
# with `npm ci` when missing) and Chromium (CHROMIUM, default /usr/bin/chromium,
# Debian package chromium): a missing one is a failure, not a skip.
# Environment: TORSIOND (default build/torsiond), CHROMIUM.
set -u
root=$(cd "$(dirname "$0")/../.." && pwd)
cd "$root" || exit 1
. tests/cli/lib.sh
D=${TORSIOND:-build/torsiond}
CHROMIUM=${CHROMIUM:-/usr/bin/chromium}
web=build/web
shot=build/web-test-failure.png
pid=""
pid_off=""

cleanup() {
    if [ -n "$pid_off" ]; then
        kill -TERM "$pid_off" 2>/dev/null
        wait "$pid_off" 2>/dev/null
    fi
    if [ -n "$pid" ]; then
        kill -CONT "$pid" 2>/dev/null
        kill -TERM "$pid" 2>/dev/null
        wait "$pid" 2>/dev/null
    fi
    rm -rf "$tmp"
}
trap cleanup EXIT
trap 'exit 1' INT TERM HUP
rm -f "$shot"

# ------------------------------------------------------------ prerequisites
[ -x "$D" ] && ok || bad "$D is missing: run make first"
if [ -x "$CHROMIUM" ]; then ok; else
    bad "Chromium not found at $CHROMIUM: install the Debian package chromium (apt-get install chromium, or scripts/deps.sh check as root), or set CHROMIUM"
fi
# Chromium aborts on a page with text when there is no font at all
# (the chromium package only recommends fonts-liberation)
if [ -n "$(find /usr/share/fonts /usr/local/share/fonts -name '*.[ot]t[fc]' 2>/dev/null | head -1)" ]; then ok; else
    bad "no fonts in /usr/share/fonts: Chromium aborts without one; install the Debian package fonts-liberation"
fi
if command -v node >/dev/null 2>&1 && command -v npm >/dev/null 2>&1; then ok; else
    bad "node/npm missing: install the Debian packages nodejs npm (scripts/deps.sh check as root)"
fi
[ "$fail" -eq 0 ] || { finish; exit 1; }

# the dashboard as served: (re)assembled when missing or different from web/
stale=""
for f in index.html app.js style.css uPlot.iife.min.js uPlot.min.css; do
    [ -f "$web/$f" ] || stale=1
done
for f in index.html app.js style.css; do
    cmp -s "web/$f" "$web/$f" || stale=1
done
if [ -n "$stale" ]; then
    sh scripts/web.sh "$web" && ok || { bad "scripts/web.sh failed"; finish; exit 1; }
fi

# playwright-core, exactly the locked version
want=$(node -p "require('./tests/web/package-lock.json').packages['node_modules/playwright-core'].version")
have=$(node -p "require('./tests/web/node_modules/playwright-core/package.json').version" 2>/dev/null || true)
if [ "$have" != "$want" ]; then
    echo "test_dashboard: installing playwright-core $want (npm ci in tests/web)" >&2
    (cd tests/web && npm ci --no-audit --no-fund >&2) && ok ||
        { bad "npm ci failed in tests/web (is registry.npmjs.org reachable?)"; finish; exit 1; }
fi

# ------------------------------------------------------------ the daemon
rw=$(head -c 18 /dev/urandom | base64 | tr '+/' '-_')
ro=$(head -c 18 /dev/urandom | base64 | tr '+/' '-_')
printf 'ops %s rw\nviewer %s ro\n' "$rw" "$ro" >"$tmp/tokens"
chmod 600 "$tmp/tokens"
# the condition-monitoring figures stored every second, a 20 s spectrum window and
# an 8 s baseline, so that cm.mjs sees history, a fixed baseline and the shift soon;
# the fatigue counted from a date (the Fatigue heading's "since" is not the start)
printf 'cm_store_s = 1\nspectrum_window_s = 20\nmode_baseline_s = 8\nfatigue_since = 2026-01-01T00:00:00Z\n' >"$tmp/on.conf"
"$D" --config "$tmp/on.conf" --port 0 --db "$tmp/t.db" --token-file "$tmp/tokens" --speed 4 --static-dir "$web" 2>"$tmp/log" &
pid=$!
wait_ready "$tmp/log" && ok || { bad "torsiond did not become ready: $not_ready"; finish; exit 1; }

# ------------------------------------------------------------ the browser
to=""
command -v timeout >/dev/null 2>&1 && to="timeout 90"
# the layout at 1400x1000 and 400x900 (screenshots build/dashboard-*.png), before
# dashboard.mjs, which ends by killing the daemon
( CHROMIUM=$CHROMIUM $to node tests/web/layout.mjs "$base" "$root/build/dashboard" 2>&1; echo "$?" >"$tmp/rc" ) | tee "$tmp/layout"
n_ok=$(grep -c '^ok - ' "$tmp/layout")
n_fail=$(grep -c '^FAIL - ' "$tmp/layout")
pass=$((pass + n_ok))
fail=$((fail + n_fail))
grep -q '^# [0-9]* ok, [0-9]* failed' "$tmp/layout" || bad "layout.mjs did not finish (exit $(cat "$tmp/rc"))"
# the condition-monitoring panels (build/dashboard-spectrum.png, -fatigue.png), and a
# second daemon with condition_monitoring = false for the panels' "off" state
printf 'condition_monitoring = false\n' >"$tmp/off.conf"
"$D" --config "$tmp/off.conf" --port 0 --db "$tmp/off.db" --speed 4 --static-dir "$web" 2>"$tmp/log-off" &
pid_off=$!
on_base=$base
if wait_ready "$tmp/log-off"; then
    ok
    off_base=$base
    base=$on_base
    command -v timeout >/dev/null 2>&1 && to="timeout 110"
    ( RW_TOKEN=$rw RO_TOKEN=$ro CHROMIUM=$CHROMIUM $to node tests/web/cm.mjs "$base" "$off_base" "$root/build" 2>&1; echo "$?" >"$tmp/rc" ) | tee "$tmp/cm"
    n_ok=$(grep -c '^ok - ' "$tmp/cm")
    n_fail=$(grep -c '^FAIL - ' "$tmp/cm")
    pass=$((pass + n_ok))
    fail=$((fail + n_fail))
    grep -q '^# [0-9]* ok, [0-9]* failed' "$tmp/cm" || bad "cm.mjs did not finish (exit $(cat "$tmp/rc"))"
else
    bad "torsiond with condition_monitoring = false did not become ready: $not_ready"
    base=$on_base
fi
kill -TERM "$pid_off" 2>/dev/null
wait "$pid_off" 2>/dev/null
pid_off=""
command -v timeout >/dev/null 2>&1 && to="timeout 150"
( TORSIOND_PID=$pid CHROMIUM=$CHROMIUM SCREENSHOT=$root/$shot \
    $to node tests/web/dashboard.mjs "$base" "$rw" "$ro" 2>&1; echo "$?" >"$tmp/rc" ) | tee "$tmp/out"
rc=$(cat "$tmp/rc" 2>/dev/null || echo 1)
# the script kills the daemon at the end (SIGKILL); reap it
kill -CONT "$pid" 2>/dev/null
kill -TERM "$pid" 2>/dev/null
wait "$pid" 2>/dev/null
pid=""

n_ok=$(grep -c '^ok - ' "$tmp/out")
n_fail=$(grep -c '^FAIL - ' "$tmp/out")
pass=$((pass + n_ok))
fail=$((fail + n_fail))
grep -q '^# [0-9]* ok, [0-9]* failed' "$tmp/out" || bad "dashboard.mjs did not finish (exit $rc)"
[ "$rc" -eq 0 ] || [ "$n_fail" -gt 0 ] || bad "dashboard.mjs exited $rc"
if [ "$fail" -gt 0 ]; then
    echo "-- torsiond log (last lines):"
    tail -15 "$tmp/log"
fi

finish
