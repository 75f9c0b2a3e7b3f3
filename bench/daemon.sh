#!/bin/sh
# Daemon benchmarks (figures, never pass/fail): HTTP throughput and latency of
# GET /api/v1/status with wrk while the engine runs in real time, the
# engine's jitter during that load, the RSS after an hour of simulated time,
# and a 1000-point history query. Usage: bench/daemon.sh [build/torsiond]
set -eu
D=${1:-build/torsiond}
command -v wrk >/dev/null || { echo "bench/daemon.sh: wrk is not installed (apt-get install wrk)"; exit 1; }
tmp=$(mktemp -d)
pid="" base=""
trap '[ -n "$pid" ] && kill "$pid" 2>/dev/null; rm -rf "$tmp"' EXIT

start() {
    "$D" --port 0 --db "$tmp/b.db" "$@" 2>"$tmp/log" &
    pid=$!
    for _ in $(seq 200); do
        port=$(sed -n 's|.*listening on http://127.0.0.1:\([0-9]*\)/.*|\1|p' "$tmp/log" | head -1)
        [ -n "$port" ] && break
        sleep 0.05
    done
    base="http://127.0.0.1:$port"
    sleep 1
}
field() { python3 -c "import json,sys; d=json.load(sys.stdin); print($1)"; }

start --speed 1
echo "== HTTP: wrk -t2 -c32 -d10s $base/api/v1/status, engine at real time"
curl -s "$base/api/v1/status" | field "d['engine']['overruns']" >"$tmp/ov0"
wrk -t2 -c32 -d10s --latency "$base/api/v1/status" | grep -E "Requests/sec|Latency|99%|50%"
curl -s "$base/api/v1/status" >"$tmp/st"
echo "engine during the load: jitter p50 $(field "d['engine']['jitter_p50_us']" <"$tmp/st") us, p99 $(field "d['engine']['jitter_p99_us']" <"$tmp/st") us, max $(field "d['engine']['jitter_max_us']" <"$tmp/st") us; overruns $(cat "$tmp/ov0") -> $(field "d['engine']['overruns']" <"$tmp/st")"
echo "(targets: >= 20000 req/s, p99 < 5 ms, engine p99 jitter < 100 us, no overruns)"
kill "$pid"; wait "$pid" 2>/dev/null || true
rm -f "$tmp"/b.db*

echo "== RSS after one hour of simulated time (speed factor 100, 36 s)"
start --speed 100
sleep 36
curl -s "$base/api/v1/status" | field "'plant time %.0f s' % d['plant_time_s']"
echo "RSS $(awk '/VmRSS/ {print $2, $3}' /proc/$pid/status) (target < 64 MB)"
now=$(date +%s)
from=$(curl -s "$base/api/v1/status" | field "int(d['time']) - 3600")
to=$((from + 3600))
echo "== history: 1000 points over the last simulated hour of one channel"
for i in 1 2 3 4 5; do
    curl -s -o /dev/null -w '%{time_total}\n' "$base/api/v1/history?channels=shaft_out_torque_Nm&from=$from&to=$to&points=1000"
done | sort -n | sed -n 3p | awk '{printf "median of 5: %.1f ms (target < 20 ms over 24 h)\n", 1000 * $1}'
echo "database $(du -h "$tmp/b.db" | cut -f1) for $(curl -s "$base/api/v1/status" | field "d['storage']['samples']") frames of 11 channels"
kill "$pid"; wait "$pid" 2>/dev/null || true
