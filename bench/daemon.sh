#!/bin/sh
# Daemon benchmarks (figures, never pass/fail): HTTP throughput and latency of
# GET /api/v1/status with wrk while the engine runs in real time, the
# engine's jitter during that load, the storage writer fed by the engine at
# speed factor 1000 on to 24 h of simulated time, the RSS then, and 1000-point
# history queries. Needs about 2 GB free in $TMPDIR (24 h of 1 kHz data) and
# takes about 3 minutes. Usage: [TORSIOND_FLAGS="--spin-us 0 ..."] bench/daemon.sh [build/torsiond]
set -eu
D=${1:-build/torsiond}
command -v wrk >/dev/null || { echo "bench/daemon.sh: wrk is not installed (apt-get install wrk)"; exit 1; }
tmp=$(mktemp -d)
pid="" base=""
trap '[ -n "$pid" ] && kill "$pid" 2>/dev/null; rm -rf "$tmp"' EXIT

start() {
    # shellcheck disable=SC2086
    "$D" --port 0 --db "$tmp/b.db" ${TORSIOND_FLAGS:-} "$@" 2>"$tmp/log" &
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
# the engine's timing figures cover the last 10-20 s: let the start-up window roll over first
sleep 9.5
echo "== HTTP: wrk -t2 -c32 -d10s $base/api/v1/status, engine at real time"
curl -s "$base/api/v1/status" | field "'%d %d' % (d['engine']['overruns'], d['engine']['overruns_late'])" >"$tmp/ov0"
wrk -t2 -c32 -d10s --latency "$base/api/v1/status" | grep -E "Requests/sec|Latency|99%|50%"
curl -s "$base/api/v1/status" >"$tmp/st"
echo "engine during the load (last $(field "'%.1f' % d['engine']['window_s']" <"$tmp/st") s, spin $(field "d['engine']['spin_us']" <"$tmp/st") us, cpu $(field "d['engine']['cpu']" <"$tmp/st")): jitter p50 $(field "d['engine']['jitter_p50_us']" <"$tmp/st") us, p99 $(field "d['engine']['jitter_p99_us']" <"$tmp/st") us, max $(field "'%.0f' % d['engine']['jitter_max_us']" <"$tmp/st") us; overruns $(cut -d' ' -f1 "$tmp/ov0") -> $(field "d['engine']['overruns']" <"$tmp/st"), of them with the wake-up alone a period late $(cut -d' ' -f2 "$tmp/ov0") -> $(field "d['engine']['overruns_late']" <"$tmp/st")"
echo "(targets: >= 20000 req/s, p99 < 5 ms, engine p99 jitter < 100 us, no overruns)"
kill "$pid"; wait "$pid" 2>/dev/null || true
rm -f "$tmp"/b.db*

echo "== storage writer fed by the engine at speed factor 1000, then 24 h of simulated time"
start --speed 1000
curl -s "$base/api/v1/status" | field "'%d %.6f' % (d['storage']['samples'], d['uptime_s'])" >"$tmp/s0"
lag=0
for _ in 1 2 3 4 5 6 7 8 9 10; do
    sleep 1
    l=$(curl -s "$base/api/v1/status" | field "d['storage']['lag_frames']")
    [ "$l" -gt "$lag" ] && lag=$l
done
curl -s "$base/api/v1/status" >"$tmp/st"
read -r s0 u0 <"$tmp/s0"
echo "stored $(field "'%.2f M samples/s over %.1f s' % ((d['storage']['samples'] - $s0) / (d['uptime_s'] - $u0) / 1e6, d['uptime_s'] - $u0)" <"$tmp/st"); ring lag at most $lag frames (of 262144) at ten looks; frames dropped $(field "d['engine']['frames_dropped']" <"$tmp/st"), plant time held back for storage $(field "'%.1f s' % d['engine']['storage_held_s']" <"$tmp/st"), storage errors $(field "d['storage']['errors']" <"$tmp/st")"
echo "(the engine is the limit here: it saturates one core at about 1000 x real time; the writer's own capacity is bench_store's figure)"
# on to 24 h of plant time (about 90 s at the engine's pace)
while [ "$(curl -s "$base/api/v1/status" | field "int(d['plant_time_s'] >= 86400)")" = 0 ]; do sleep 2; done
curl -s "$base/api/v1/status" >"$tmp/st"
echo "== after $(field "'%.1f' % (d['plant_time_s'] / 3600)" <"$tmp/st") h of simulated time at 1 kHz"
echo "RSS $(awk '/VmRSS/ {print $2, $3}' /proc/$pid/status) (target < 64 MB after an hour)"
python3 bench/history.py "$port" 101
curl -s "$base/api/v1/status" >"$tmp/st"
bytes=$(stat -c %s "$tmp/b.db")
echo "database $bytes B (WAL aside) for $(field "d['storage']['frames']" <"$tmp/st") frames of 11 channels: $(field "'%.2f' % ($bytes / d['storage']['samples'])" <"$tmp/st") B/sample (target <= 4, stretch <= 2)"
kill "$pid"; wait "$pid" 2>/dev/null || true
