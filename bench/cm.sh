#!/bin/sh
# Condition monitoring against the engine's timing (figures, never pass/fail):
# torsiond at real time on the reference drive, with condition_monitoring =
# true and = false in turn (three times each, alternating, so that a change in the
# machine's load shows as scatter rather than as a difference), each read
# 21 s after its start (the engine's timing window covers the last 10-20 s,
# the start-up rolled out of it): jitter p50/p99/max and the overruns in the
# window; and the CPU time of the monitor thread (td-watch, where cm_feed runs
# in simulation) and of the engine thread (td-engine) over the last 10 s, in
# ms per second of 1 kHz data (speed 1: a second of data a second). The cost
# of cm_feed alone is build/bench/bench_cm's.
# Usage: bench/cm.sh [build/torsiond]
set -eu
D=${1:-build/torsiond}
tmp=$(mktemp -d)
pid=""
trap '[ -n "$pid" ] && kill "$pid" 2>/dev/null; rm -rf "$tmp"' EXIT
field() { python3 -c "import json,sys; d=json.load(sys.stdin); print($1)"; }
# thread_cpu PID NAME: the CPU time of the daemon's thread named NAME
# (common/thread.h), in ms: the first field of its schedstat (ns on the CPU)
thread_cpu() {
    for t in /proc/"$1"/task/*; do
        [ "$(cat "$t/comm" 2>/dev/null)" = "$2" ] || continue
        awk '{ printf "%.3f\n", $1 / 1e6 }' "$t/schedstat"
        return
    done
    echo 0
}
run() { # run true|false
    printf 'condition_monitoring = %s\n' "$1" >"$tmp/c.conf"
    rm -f "$tmp"/b.db*
    "$D" --config "$tmp/c.conf" --port 0 --db "$tmp/b.db" --speed 1 2>"$tmp/log" &
    pid=$!
    port=""
    for _ in $(seq 200); do
        port=$(sed -n 's|.*listening on http://127.0.0.1:\([0-9]*\)/.*|\1|p' "$tmp/log" | head -1)
        [ -n "$port" ] && break
        sleep 0.05
    done
    sleep 11
    cpu0=$(thread_cpu "$pid" td-watch) eng0=$(thread_cpu "$pid" td-engine)
    sleep 10
    cpu1=$(thread_cpu "$pid" td-watch) eng1=$(thread_cpu "$pid" td-engine)
    curl -s "http://127.0.0.1:$port/api/v1/status" >"$tmp/st"
    printf '%-27s %8s %8s %8s %10s %9s %11s %11s\n' "condition_monitoring=$1" \
        "$(field "'%.1f' % d['engine']['jitter_p50_us']" <"$tmp/st")" \
        "$(field "'%.1f' % d['engine']['jitter_p99_us']" <"$tmp/st")" \
        "$(field "'%.0f' % d['engine']['jitter_max_us']" <"$tmp/st")" \
        "$(field "d['engine']['window_overruns']" <"$tmp/st")" \
        "$(field "'%.1f' % d['engine']['window_s']" <"$tmp/st")" \
        "$(echo "$cpu0 $cpu1" | awk '{printf "%.2f", ($2 - $1) / 10}')" \
        "$(echo "$eng0 $eng1" | awk '{printf "%.2f", ($2 - $1) / 10}')"
    kill "$pid"
    wait "$pid" 2>/dev/null || true
    pid=""
}
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg), $(nproc) cores"
printf '%-27s %8s %8s %8s %10s %9s %11s %11s\n' "" "p50 us" "p99 us" "max us" "overruns" "window s" \
    "watch ms/s" "engine ms/s"
for _ in 1 2 3; do
    run true
    run false
done
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
