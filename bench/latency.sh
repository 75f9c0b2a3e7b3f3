#!/bin/sh
# The rig's loop over UDP (figures, never pass/fail; docs/performance.md):
#   1. latency: build/tools/udp_latency sends a sample of the controller's
#      channels at 1 kHz to torsiond's udp_listen and receives the command
#      datagrams (command_udp); a sample's latency runs from just before its
#      send to the first command whose sample_t is its time stamp
#      (CLOCK_REALTIME of this machine at both ends); each sample is sent at a
#      random point of its ms (a rig's clock is not in phase with the engine's
#      periods), so the wait for the next period (0..1 ms) is in the figure.
#      BENCH_LATENCY_S s a run
#      (default 10). The issue's target: p99 < 2 ms.
#   2. sustained ingest with the controller running: torsion replay --udp
#      sends a recorded run (10 channels a line, one line a datagram) at a
#      fixed rate (--speed) and as fast as it can (--no-pace), BENCH_RATE_S s
#      a run (default 5); what was stored or lost comes from the daemon's
#      counters (status: rig.udp, rig.ingest), the kernel's share as sent
#      minus received.
# Each figure: 3 runs, the median and the range. Everything runs on free
# loopback ports in a temp dir; what was started is stopped by PID.
# Usage: bench/latency.sh [build/torsion] [build/torsiond] [build/tools/udp_latency]
set -eu
T=${1:-build/torsion}
D=${2:-build/torsiond}
U=${3:-build/tools/udp_latency}
LAT_S=${BENCH_LATENCY_S:-10}
RATE_S=${BENCH_RATE_S:-5}
RUNS=3
for f in "$T" "$D" "$U"; do
    [ -x "$f" ] || { echo "bench/latency.sh: $f is not built (make all build/tools/udp_latency)"; exit 1; }
done
tmp=$(mktemp -d)
pids=""
cleanup() {
    for p in $pids; do kill "$p" 2>/dev/null || true; wait "$p" 2>/dev/null || true; done
    rm -rf "$tmp"
}
trap cleanup EXIT
trap 'exit 130' INT TERM HUP PIPE
PY=$(python3 -c 'import sys; print(sys.executable)')
stop() { kill "$1" 2>/dev/null || true; wait "$1" 2>/dev/null || true; pids=$(echo "$pids" | sed "s/ $1\b//"); }
# stats "VALUES": median [min, max]
stats() { "$PY" -c "import sys; v=sorted(float(x) for x in sys.argv[1].split()); g=lambda x: '%.0f' % x if abs(x) >= 1e4 else '%.4g' % x; print('%s [%s, %s]' % (g(v[len(v)//2]), g(v[0]), g(v[-1])))" "$1"; }
wait_for() { for _ in $(seq 200); do grep -q "$2" "$1" 2>/dev/null && return 0; sleep 0.05; done; return 1; }

# start_rig RX_PORT: torsiond in rig mode (log $tmp/log, pid $dpid, $base and $udp set)
start_rig() {
    rm -f "$tmp/rig.db"*
    "$D" --source rig --port 0 --db "$tmp/rig.db" --udp-listen 127.0.0.1:0 --command-udp "127.0.0.1:$1" 2>"$tmp/log" &
    dpid=$!
    pids="$pids $dpid"
    wait_for "$tmp/log" "udp: listening on" && wait_for "$tmp/log" "api: listening on" ||
        { echo "bench/latency.sh: torsiond did not start: $(tail -3 "$tmp/log")"; exit 1; }
    udp=$(sed -n 's|.*udp: listening on 127.0.0.1:\([0-9]*\) .*|\1|p' "$tmp/log" | head -1)
    base=http://127.0.0.1:$(sed -n 's|.*listening on http://127.0.0.1:\([0-9]*\)/.*|\1|p' "$tmp/log" | head -1)
}

echo "bench/latency.sh: $(nproc) CPUs, load average $(cut -d' ' -f1-3 /proc/loadavg) (other builds and tests share this machine)"

# ---- 1. latency: a sample in, the command that used it out --------------------------------------
p50="" p99="" mx="" unused=""
for r in $(seq $RUNS); do
    rm -f "$tmp/rx" "$tmp/target"
    "$U" "$tmp/rx" "$tmp/target" "$LAT_S" >"$tmp/lat.json" 2>"$tmp/lat.err" &
    cp=$!
    pids="$pids $cp"
    for _ in $(seq 200); do [ -s "$tmp/rx" ] && break; sleep 0.05; done
    start_rig "$(cat "$tmp/rx")"
    echo "$udp" >"$tmp/target.tmp" && mv "$tmp/target.tmp" "$tmp/target"
    wait "$cp" || { echo "bench/latency.sh: udp_latency: $(cat "$tmp/lat.err")"; exit 1; }
    pids=$(echo "$pids" | sed "s/ $cp\b//")
    stop "$dpid"
    echo "  latency run $r: $(cat "$tmp/lat.json")"
    p50="$p50 $("$PY" -c "import json; print(json.load(open('$tmp/lat.json'))['p50_ms'])")"
    p99="$p99 $("$PY" -c "import json; print(json.load(open('$tmp/lat.json'))['p99_ms'])")"
    mx="$mx $("$PY" -c "import json; print(json.load(open('$tmp/lat.json'))['max_ms'])")"
    unused="$unused $("$PY" -c "import json; d=json.load(open('$tmp/lat.json')); print(100.0 * d['unused'] / d['sent'])")"
done
echo "latency, sample sent -> command received (ms, $RUNS runs of ${LAT_S} s at 1 kHz): p50 $(stats "$p50"), p99 $(stats "$p99"), max $(stats "$mx"); samples no period used: $(stats "$unused") %"

# ---- 2. sustained ingest, the controller running --------------------------------------------------
"$T" simulate --duration 2 --out "$tmp/run.csv" 2>/dev/null
"$PY" - "$tmp" <<'PY' &
import os, socket, sys, time
tmp = sys.argv[1]
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
s.settimeout(0.2)
open(tmp + "/sink.tmp", "w").write(str(s.getsockname()[1]))
os.rename(tmp + "/sink.tmp", tmp + "/sink")
end = time.time() + 900
while time.time() < end and not os.path.exists(tmp + "/sink_stop"):
    try:
        s.recv(65536)
    except socket.timeout:
        pass
PY
sink=$!
pids="$pids $sink"
for _ in $(seq 200); do [ -s "$tmp/sink" ] && break; sleep 0.05; done
start_rig "$(cat "$tmp/sink")"
counters() { curl -s "$base/api/v1/status" | "$PY" -c "import json,sys; d=json.load(sys.stdin)['rig']; u=d['udp']; i=d['ingest']; print(u['datagrams'], u['accepted'], u['dropped'], i['stored'], i['dropped_samples'])"; }
run=0
for rate in 1000 10000 50000 max; do
    got="" stored="" klost="" dlost=""
    for r in $(seq $RUNS); do
        run=$((run + 1))
        t0=$(($(date +%s) - 80000 + 1000 * run))
        if [ "$rate" = max ]; then
            rows=$((200000 * RATE_S)) pace=--no-pace
        else
            rows=$((rate * RATE_S)) pace="--speed $((rate / 1000))"
        fi
        before=$(counters)
        # shellcheck disable=SC2086
        "$T" replay "$tmp/run.csv" --udp "127.0.0.1:$udp" $pace --loop --rows "$rows" --t0 "$t0" --json \
            >"$tmp/rep.json" 2>"$tmp/rep.err" || { echo "bench/latency.sh: replay: $(tail -2 "$tmp/rep.err")"; exit 1; }
        sleep 1 # the writer's queue drained and committed
        after=$(counters)
        line=$("$PY" - "$tmp/rep.json" "$before" "$after" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
b = [int(x) for x in sys.argv[2].split()]
a = [int(x) for x in sys.argv[3].split()]
dg, acc, drop, st, dsm = (a[i] - b[i] for i in range(5))
sent, el = r["sent"]["rows"], r["elapsed_s"]  # one row a datagram
samples = r["sent"]["samples"]
print("%.0f %.3f %.3f %.3f %d %d %d %d %d" % (sent / el, 100.0 * st / samples, 100.0 * (sent - dg) / sent,
      100.0 * drop / sent, sent, dg, acc, drop, st))
PY
)
        set -- $line
        echo "  rate $rate run $r: sent $5 datagrams at $1/s; received $6, accepted $7, dropped by the daemon $8; samples stored $9 ($2 %)"
        got="$got $1" stored="$stored $2" klost="$klost $3" dlost="$dlost $4"
    done
    echo "UDP ingest at $rate datagrams/s (10 samples each, $RUNS runs of ${RATE_S} s): achieved $(stats "$got")/s; stored $(stats "$stored") % of the samples; lost in the kernel $(stats "$klost") %, dropped by the daemon $(stats "$dlost") %"
done
engine=$(curl -s "$base/api/v1/status" | "$PY" -c "import json,sys; d=json.load(sys.stdin); e=d['engine']; print('%d periods, %d overruns, jitter p99 %s us, %d command datagrams' % (e['periods'], e['overruns'], e['jitter_p99_us'], d['command']['seq']))")
echo "  the engine and its controller meanwhile: $engine"
touch "$tmp/sink_stop"
stop "$sink"
stop "$dpid"
