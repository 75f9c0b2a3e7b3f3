#!/bin/sh
# Fault tests: the daemon attacked as a hostile or careless client and a
# failing machine would attack it. Each case once crashed, hung or lied;
# each is reproduced here so that it stays fixed (issue 9).
set -u
. "$(dirname "$0")/lib.sh"
D=${TORSIOND:-build/torsiond}
db="$tmp/t.db"

start() { # start [extra flags...]: sets $pid and $base
    "$D" --port 0 --db "$db" "$@" 2>"$tmp/log" &
    pid=$!
    wait_ready "$tmp/log" && return 0
    bad "daemon did not become ready: $not_ready"
    return 1
}
req() { # req EXPECTED_STATUS METHOD PATH [curl args...]: body in $tmp/body
    want=$1 m=$2 p=$3; shift 3
    got=$(curl -s -o "$tmp/body" -D "$tmp/hdr" -w '%{http_code}' -X "$m" "$base$p" "$@")
    if [ "$got" = "$want" ]; then ok; else bad "$m $p -> $got, want $want: $(head -c 300 "$tmp/body")"; fi
}
alive() { kill -0 "$pid" 2>/dev/null && ok || bad "daemon died: $1: $(tail -3 "$tmp/log")"; }

start || { finish; exit 1; }
sleep 1.5
now=$(date +%s)
all=motor_speed_rpm,tool_speed_rpm,motor_torque_Nm,load_torque_Nm,shaft_in_torque_Nm,shaft_out_torque_Nm,housing_angle_rad,housing_torque_Nm,damping_Nspm,damping_cmd_Nspm,stator_current_A

# the CSV history writer overran its buffer with one bucket (heap overflow)
req 200 GET "/api/v1/history?channels=housing_torque_Nm&from=$((now-30))&to=$now&points=1&format=csv"
alive "csv, one channel, points=1"
[ "$(wc -l <"$tmp/body")" -eq 2 ] && ok || bad "csv points=1: $(cat "$tmp/body")"
req 200 GET "/api/v1/history?channels=$all&from=$((now-30))&to=$now&points=1&format=csv"
alive "csv, all channels, points=1"
req 200 GET "/api/v1/history?channels=$all&from=$((now-30))&to=$now&points=1"
alive "json, all channels, points=1"
python3 -c "import json; json.load(open('$tmp/body'))" && ok || bad "json points=1 does not parse"
req 200 GET "/api/v1/history?channels=$all&from=$((now-30))&to=$now&points=10000&format=csv"
alive "csv, all channels, points=10000"
[ "$(wc -l <"$tmp/body")" -eq 10001 ] && ok || bad "csv points=10000: $(wc -l <"$tmp/body") lines"
req 200 GET /metrics
alive "metrics"

kill -TERM "$pid"; wait "$pid"
finish
