#!/bin/sh
# Sustained ingest from one client (figures, never pass/fail): torsion replay
# --no-pace sends a recorded run (torsion simulate, 6 channels) in batches of
# 10,000 lines as fast as the server answers, 3 runs of BENCH_ROWS rows
# (default 1,000,000 rows = 6 M samples) each, median printed.
#   1. InfluxDB 1.x from Debian (package influxdb; scripts/deps.sh bench), the
#      anchor: line protocol over HTTP (/write), and over its UDP listener.
#   2. torsiond in rig mode: each format over HTTP (/api/v1/ingest), then UDP
#      and MQTT (through a mosquitto broker started here: QoS 1 messages of
#      BENCH_MQTT_LINES lines, default "1000 10000", onto torsiond's ingest
#      topic, its controller running every period; 3 runs each, the median
#      and the range of what torsiond stored per second); each section is
#      skipped, saying why, while torsiond refuses the flags it needs.
#   BENCH_ONLY=mqtt runs the MQTT section alone (and BENCH_ONLY=http, udp,
#   influx theirs).
# Everything runs on free loopback ports in a temp dir with a generated
# configuration, and what was started is stopped by PID.
# Usage: [BENCH_ROWS=N] [BENCH_ONLY=influx|http|udp|mqtt] [BENCH_MQTT_LINES="N ..."]
#        bench/ingest.sh [build/torsion] [build/torsiond]
set -eu
T=${1:-build/torsion}
D=${2:-build/torsiond}
ROWS=${BENCH_ROWS:-1000000}
ONLY=${BENCH_ONLY:-}
MQTT_LINES=${BENCH_MQTT_LINES:-1000 10000}
want() { [ -z "$ONLY" ] || [ "$ONLY" = "$1" ]; }
BATCH=10000
CHANNELS=motor_speed_rpm,tool_speed_rpm,shaft_in_torque_Nm,shaft_out_torque_Nm,housing_angle_rad,housing_torque_Nm
# torsiond in rig mode: --source rig; UDP: --udp-listen ADDR:PORT (docs/operations.md); MQTT:
# the keys mqtt_host, mqtt_port, mqtt_ingest_topic in a configuration file (docs/rig.md)
RIG_FLAGS=${TORSIOND_RIG_FLAGS:---source rig}

tmp=$(mktemp -d)
pids=""
cleanup() {
    for p in $pids; do kill "$p" 2>/dev/null || true; wait "$p" 2>/dev/null || true; done
    rm -rf "$tmp"
}
trap cleanup EXIT
trap 'exit 130' INT TERM HUP PIPE
PY=$(python3 -c 'import sys; print(sys.executable)')
free_port() { "$PY" -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
jfield() { "$PY" -c "import json,sys; d=json.load(open(sys.argv[1])); print($2)" "$1"; }
median() { sort -g | awk '{a[NR] = $1} END {print a[int((NR + 1) / 2)]}'; }
stop() { kill "$1" 2>/dev/null || true; wait "$1" 2>/dev/null || true; pids=$(echo "$pids" | sed "s/ $1\b//"); }

[ -x "$T" ] || { echo "bench/ingest.sh: $T is not built (make all)"; exit 1; }
secs=$((ROWS / 1000))
[ "$secs" -gt 100 ] && secs=100
[ "$secs" -lt 1 ] && secs=1
echo "== a recorded run: torsion simulate (1 kHz, $secs s: $((secs * 1000)) rows, a whole number of batches); $ROWS rows a run (--loop), 6 channels, $BATCH-line batches"
"$T" simulate --duration "$secs.0" --out "$tmp/run.csv.full" 2>/dev/null
head -n $((secs * 1000 + 1)) "$tmp/run.csv.full" >"$tmp/run.csv" # t = 0 .. secs - 0.001
rm -f "$tmp/run.csv.full"
now=$(date +%s)
run_no=0

# replays NAME ARGS...: RUNS runs of `torsion replay --no-pace ARGS`, each at its
# own t0 in the last day (1100 s apart, so no two runs share a time stamp);
# prints the median of the replay's samples/s and sets $last (its report)
replays() {
    name=$1; shift
    rates="" fail=""
    for k in 1 2 3; do
        run_no=$((run_no + 1))
        t0=$((now - 86400 + 600 + run_no * 1100))
        last="$tmp/replay.$run_no.json"
        if ! "$T" replay "$tmp/run.csv" --no-pace --loop --rows "$ROWS" --batch "$BATCH" --channels "$CHANNELS" \
            --t0 "$t0" --timeout 60 --json "$@" >"$last" 2>"$tmp/replay.err"; then
            fail="$(grep -E 'refusal|torsion replay: [a-z]+ [0-9.]+:|connect|mqtt|udp' "$tmp/replay.err" | tail -2)"
        fi
        rates="$rates $(jfield "$last" "d['samples_per_s']")"
    done
    m=$(for r in $rates; do echo "$r"; done | median)
    printf '%-58s %6.2f M samples/s  (runs: %s)\n' "$name" "$(echo "$m" | awk '{print $1 / 1e6}')" \
        "$(for r in $rates; do printf '%.2f ' "$(echo "$r" | awk '{print $1 / 1e6}')"; done)"
    [ -z "$fail" ] || echo "    not everything was acknowledged: $fail"
}

# --- 1. InfluxDB 1.x ---
if ! want influx; then
    :
elif command -v influxd >/dev/null 2>&1; then
    ip=$(free_port) rp=$(free_port) up=$(free_port)
    mkdir -p "$tmp/influx"
    cat >"$tmp/influx/influxdb.conf" <<EOF
reporting-disabled = true
bind-address = "127.0.0.1:$rp"
[meta]
  dir = "$tmp/influx/meta"
[data]
  dir = "$tmp/influx/data"
  wal-dir = "$tmp/influx/wal"
  query-log-enabled = false
[monitor]
  store-enabled = false
[subscriber]
  enabled = false
[continuous_queries]
  enabled = false
[http]
  bind-address = "127.0.0.1:$ip"
  log-enabled = false
[logging]
  level = "warn"
[[udp]]
  enabled = true
  bind-address = "127.0.0.1:$up"
  database = "bench"
  batch-size = 5000
  batch-timeout = "1s"
  read-buffer = 8388608
EOF
    influxd run -config "$tmp/influx/influxdb.conf" >"$tmp/influx/log" 2>&1 &
    ipid=$!; pids="$pids $ipid"
    ready=""
    for _ in $(seq 300); do
        [ "$(curl -s -o /dev/null -w '%{http_code}' "http://127.0.0.1:$ip/ping")" = 204 ] && { ready=1; break; }
        kill -0 "$ipid" 2>/dev/null || break
        sleep 0.1
    done
    if [ -z "$ready" ]; then
        echo "InfluxDB did not start: $(tail -3 "$tmp/influx/log")"
    else
        curl -s -XPOST "http://127.0.0.1:$ip/query" --data-urlencode "q=CREATE DATABASE bench" >/dev/null
        echo "== $(influxd version | cut -d' ' -f1-2) (Debian), 127.0.0.1:$ip, data in $tmp/influx"
        replays "InfluxDB: line protocol over HTTP (/write, precision=ns)" \
            --format lp --to "http://127.0.0.1:$ip/write?db=bench&precision=ns"
        count=$(curl -s "http://127.0.0.1:$ip/query?db=bench" --data-urlencode "q=SELECT count(motor_speed_rpm) FROM torsion" |
            "$PY" -c "import json,sys; print(json.load(sys.stdin)['results'][0]['series'][0]['values'][0][1])")
        echo "    InfluxDB holds $count points of motor_speed_rpm (3 runs x $ROWS rows sent)"
        # UDP: no acknowledgement; what InfluxDB stored, once its batcher flushed
        before=$count
        run_no=$((run_no + 1))
        "$T" replay "$tmp/run.csv" --no-pace --loop --rows "$ROWS" --channels "$CHANNELS" --udp "127.0.0.1:$up" \
            --per-datagram 100 --t0 $((now - 86400 + 600 + run_no * 1100)) --json >"$tmp/udp.json" 2>/dev/null || true
        sleep 2
        count=$(curl -s "http://127.0.0.1:$ip/query?db=bench" --data-urlencode "q=SELECT count(motor_speed_rpm) FROM torsion" |
            "$PY" -c "import json,sys; print(json.load(sys.stdin)['results'][0]['series'][0]['values'][0][1])")
        printf '%-58s %6.2f M samples/s sent; %.1f %% of the rows stored (%d of %d)\n' \
            "InfluxDB: line protocol over UDP (100 lines a datagram)" \
            "$(jfield "$tmp/udp.json" "d['samples_per_s'] / 1e6")" \
            "$(echo "$count $before $ROWS" | awk '{print 100 * ($1 - $2) / $3}')" $((count - before)) "$ROWS"
        echo "    (UDP has no flow control: what a flood loses is the figure; InfluxDB 1.x has no MQTT input)"
    fi
    stop "$ipid"
else
    echo "== InfluxDB: skipped: influxd is not installed (scripts/deps.sh bench installs Debian's influxdb)"
fi

# --- 2. torsiond in rig mode ---
[ -x "$D" ] || { echo "== torsiond: skipped: $D is not built"; exit 0; }
probe() { # probe FLAGS...: 0 when torsiond --check-config accepts them; the refusal in $why
    # shellcheck disable=SC2086
    "$D" $RIG_FLAGS "$@" --check-config --db "$tmp/probe.db" >/dev/null 2>"$tmp/probe.err" && return 0
    why=$(grep -v '^<' "$tmp/probe.err" | head -1)
    return 1
}
if ! probe; then
    echo "== torsiond: skipped: torsiond refuses '$RIG_FLAGS' ($why)"
    exit 0
fi
printf 'bench bench-token-0123456789abcdef rw\n' >"$tmp/tokens"
chmod 600 "$tmp/tokens"
tpid="" base=""
start_torsiond() { # start_torsiond [flags...]: a fresh database; sets $tpid, $base
    rm -f "$tmp"/rig.db*
    # shellcheck disable=SC2086
    "$D" $RIG_FLAGS --port 0 --db "$tmp/rig.db" --token-file "$tmp/tokens" "$@" 2>"$tmp/torsiond.log" &
    tpid=$!; pids="$pids $tpid"
    port=""
    for _ in $(seq 200); do
        port=$(sed -n 's|.*listening on http://127.0.0.1:\([0-9]*\)/.*|\1|p' "$tmp/torsiond.log" | head -1)
        [ -n "$port" ] && break
        sleep 0.05
    done
    base="http://127.0.0.1:$port"
    [ -n "$port" ] || { echo "torsiond did not start: $(tail -3 "$tmp/torsiond.log")"; return 1; }
}
# samples of the rig's the writer stored (status rig.ingest.stored)
stored() { curl -s "$base/api/v1/status" | "$PY" -c "import json,sys; print(json.load(sys.stdin)['rig']['ingest']['stored'])"; }
# settle S0 T0 SENT, after a replay without acknowledgement (S0 samples stored at
# time T0, when it started): waits until the stored count stops growing (1 s
# unchanged, at most 60 s) and prints the rate it grew at and how much of SENT
settle() {
    s1=$(stored) t1=$(date +%s.%N) same=0
    for _ in $(seq 600); do
        sleep 0.1
        s=$(stored)
        if [ "$s" = "$s1" ]; then same=$((same + 1)); [ "$same" -ge 10 ] && break; else s1=$s t1=$(date +%s.%N) same=0; fi
    done
    echo "$1 $s1 $2 $t1 $3" | awk '{printf "%.2f M samples/s stored; %d of %d samples stored", ($2 - $1) / ($4 - $3) / 1e6, $2 - $1, $5}'
}

if want http; then
    start_torsiond || exit 0
    echo "== torsiond ($RIG_FLAGS), $base, database in $tmp"
    for f in lp csv json json-list; do
        replays "torsiond: $f over HTTP (/api/v1/ingest)" --format "$f" --to "$base/api/v1/ingest" --token-file "$tmp/tokens"
    done
    stop "$tpid"
fi

uport=$(free_port)
if ! want udp; then
    :
elif probe --udp-listen "127.0.0.1:$uport"; then
    start_torsiond --udp-listen "127.0.0.1:$uport" || exit 0
    s0=$(stored) t0=$(date +%s.%N)
    run_no=$((run_no + 1))
    "$T" replay "$tmp/run.csv" --no-pace --loop --rows "$ROWS" --channels "$CHANNELS" --udp "127.0.0.1:$uport" \
        --per-datagram 100 --t0 $((now - 86400 + 600 + run_no * 1100)) --json >"$tmp/udp.json" 2>/dev/null || true
    printf '%-58s %6.2f M samples/s sent; %s\n' "torsiond: line protocol over UDP (100 lines a datagram)" \
        "$(jfield "$tmp/udp.json" "d['samples_per_s'] / 1e6")" "$(settle "$s0" "$t0" $((ROWS * 6)))"
    stop "$tpid"
else
    echo "torsiond: UDP skipped: torsiond refuses '--udp-listen 127.0.0.1:$uport' ($why)"
fi

want mqtt || exit 0
MOSQ=$(command -v mosquitto || echo /usr/sbin/mosquitto)
if [ ! -x "$MOSQ" ]; then
    echo "torsiond: MQTT skipped: no mosquitto binary (scripts/deps.sh bench installs it)"
    exit 0
fi
mport=$(free_port)
# the format by the topic's last level (mqtt_ingest_format auto: .../json is JSON)
printf 'mqtt_host = 127.0.0.1\nmqtt_port = %s\nmqtt_ingest_topic = bench/torsion/#\nmqtt_ingest_qos = 1\n' "$mport" >"$tmp/mqtt.conf"
# settled NAME S0 T0 SENT: after a run (S0 stored at T0, its start), waits until the stored
# count stops growing; appends "rate stored" to $tmp/NAME.rates and prints the run's line
settled() {
    out=$(settle "$2" "$3" "$4")
    echo "$out" | awk '{print $1 * 1e6}' >>"$tmp/$1.rates"
    echo "$out"
}
if probe --config "$tmp/mqtt.conf"; then
    printf 'listener %s 127.0.0.1\nallow_anonymous true\npersistence false\n' "$mport" >"$tmp/mosquitto.conf"
    "$MOSQ" -c "$tmp/mosquitto.conf" >"$tmp/mosquitto.log" 2>&1 &
    mpid=$!; pids="$pids $mpid"
    sleep 0.5
    start_torsiond --config "$tmp/mqtt.conf" || exit 0
    for _ in $(seq 100); do # its subscription
        curl -s "$base/api/v1/status" | grep -q '"subscribed":true' && break
        sleep 0.05
    done
    echo "== torsiond ($RIG_FLAGS) over MQTT: $("$MOSQ" -h 2>/dev/null | head -1 | cut -d' ' -f1-3), 127.0.0.1:$mport, QoS 1; torsiond $base"
    for case in $(for n in $MQTT_LINES; do echo "lp:$n"; done) json:10000; do
        f=${case%%:*} n=${case#*:}
        : >"$tmp/$f$n.rates"
        for k in 1 2 3; do
            s0=$(stored) t0=$(date +%s.%N)
            run_no=$((run_no + 1))
            "$T" replay "$tmp/run.csv" --no-pace --loop --rows "$ROWS" --batch "$n" --channels "$CHANNELS" \
                --mqtt "127.0.0.1:$mport" --topic "bench/torsion/$f" --format "$f" --timeout 60 \
                --t0 $((now - 86400 + 600 + run_no * 1100)) --json >"$tmp/mqtt.json" 2>/dev/null || true
            printf '    run %d: %.2f M samples/s published (PUBACK); %s\n' "$k" \
                "$(jfield "$tmp/mqtt.json" "d['samples_per_s'] / 1e6")" "$(settled "$f$n" "$s0" "$t0" $((ROWS * 6)))"
        done
        sort -g "$tmp/$f$n.rates" | awk -v name="torsiond: $f over MQTT (QoS 1, $n $([ "$f" = lp ] && echo lines || echo rows) a message)" \
            '{a[NR] = $1} END {printf "%-58s %6.2f M samples/s stored  (median of 3; range %.2f-%.2f)\n", name, a[2] / 1e6, a[1] / 1e6, a[3] / 1e6}'
    done
    curl -s "$base/api/v1/status" | "$PY" -c "
import json, sys
d = json.load(sys.stdin)
m, r = d['mqtt'], d['rig']['ingest']
print('    torsiond: %d messages in, %d refused; %d samples stored, %d dropped (queue full)' % (m['msgs_in'], m['msgs_refused'], r['stored'], r['dropped_samples']))"
    stop "$tpid"
    stop "$mpid"
else
    echo "torsiond: MQTT skipped: torsiond refuses mqtt_host, mqtt_port, mqtt_ingest_topic in --config ($why)"
fi
