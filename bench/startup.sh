#!/bin/sh
# The engine's work per period through operator start-ups and load changes
# (figures, never pass/fail): for each model, a daemon at real time, its
# timing window let roll over, then 5 start-ups and 3 load changes through
# the API; prints engine.compute_max_us before and after (the largest work of
# one 1 ms period in the last 10-20 s) and how long the off-thread builds
# took. Three rounds per model. Usage: bench/startup.sh [build/torsiond]
set -eu
D=${1:-build/torsiond}
tmp=$(mktemp -d)
pid=""
trap '[ -n "$pid" ] && kill "$pid" 2>/dev/null; rm -rf "$tmp"' EXIT
printf 'bench %s rw\n' "bench-secret-token-0123" >"$tmp/tok"
chmod 600 "$tmp/tok"
A="Authorization: Bearer bench-secret-token-0123"
field() { python3 -c "import json,sys; d=json.load(sys.stdin); print($1)"; }
for round in 1 2 3; do
    for model in fem hybrid; do
        rm -f "$tmp"/a.db*
        "$D" --port 0 --db "$tmp/a.db" --token-file "$tmp/tok" --model "$model" 2>"$tmp/log" &
        pid=$!
        port=""
        for _ in $(seq 200); do
            port=$(sed -n 's|.*listening on http://127.0.0.1:\([0-9]*\)/.*|\1|p' "$tmp/log" | head -1)
            [ -n "$port" ] && break
            sleep 0.05
        done
        b="http://127.0.0.1:$port"
        sleep 21 # the daemon's own start-up leaves the 10-20 s timing window
        idle=$(curl -s "$b/api/v1/status" | field "'%.0f' % d['engine']['compute_max_us']")
        for _ in 1 2 3 4 5; do
            curl -s -o /dev/null -X POST -H "$A" -d '{"action":"startup"}' "$b/api/v1/scenario"
            sleep 0.4
        done
        for k in 0.425 1 0.7; do
            curl -s -o /dev/null -X POST -H "$A" -d "{\"load\":{\"k\":$k}}" "$b/api/v1/scenario"
            sleep 0.4
        done
        sleep 1.2
        curl -s "$b/api/v1/status" >"$tmp/st"
        echo "round $round, $model: compute max $idle us idle, $(field "'%.0f us through 5 start-ups and 3 load changes (start-ups %d, last build %.1f ms off the engine thread, overruns %d)' % (d['engine']['compute_max_us'], d['engine']['startups'], d['engine']['last_build_ms'], d['engine']['window_overruns'])" <"$tmp/st")"
        kill "$pid"
        wait "$pid" 2>/dev/null || true
        pid=""
    done
done
echo "(target: compute max below the 1 ms period through start-ups and load changes, both models)"
