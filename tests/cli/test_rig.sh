#!/bin/sh
# Rig mode against the real torsiond (--source rig): POST /api/v1/ingest in
# the three formats with the ingest, ro and rw tokens and every refusal
# (400/413/415 naming line and field), the routes a rig refuses (409), GET
# /api/v1/command, status and /metrics, line-protocol datagrams by UDP
# reaching the controller and the command coming back as one datagram a
# period to a receiver on a free loopback port, the watchdog (samples stop:
# fallback and "measurements stale"; they flow again: recovery), an unknown
# channel reported once; the rig's start refusals; the route in simulation.
#
# A well-formed batch reaches the controller and, once its samples are
# committed, is answered 200 with the counts (STORED below).
set -u
. "$(dirname "$0")/lib.sh"
D=${TORSIOND:-build/torsiond}
STORED=200
printf 'ops %s rw\nviewer %s ro\ndaq %s ingest\n' "rw-secret-token-0123" "ro-secret-token-0123" \
    "daq-secret-token-0123" >"$tmp/tokens"
chmod 600 "$tmp/tokens"
RW="Authorization: Bearer rw-secret-token-0123"
RO="Authorization: Bearer ro-secret-token-0123"
IN="Authorization: Bearer daq-secret-token-0123"
pids=""
trap 'touch "$tmp/stop"; for p in $pids; do kill "$p" 2>/dev/null; done; sleep 0.2; rm -rf "$tmp"' EXIT

req() { # req WANT METHOD PATH [curl args...]: body in $tmp/body
    want=$1 m=$2 p=$3; shift 3
    got=$(curl -s -o "$tmp/body" -D "$tmp/hdr" -w '%{http_code}' -X "$m" "$base$p" "$@")
    if [ "$got" = "$want" ]; then ok; else bad "$m $p -> $got, want $want: $(head -c 300 "$tmp/body")"; fi
}
body_has() { grep -qF -- "$1" "$tmp/body" && ok || bad "body lacks '$1': $(head -c 300 "$tmp/body")"; }
json() { python3 -c "import json,sys; d=json.load(open('$tmp/body')); $1" && ok || bad "json check failed: $1 on $(head -c 400 "$tmp/body")"; }
# wait_status SECONDS PYTHON-CONDITION-ON-d: polls the status every 20 ms in
# one python3 process (its start-up alone can take 0.5 s on a busy machine);
# the last document lands in $tmp/body, the Unix time the condition held in
# $tmp/when
cat >"$tmp/poll.py" <<'PY'
import json, sys, time, urllib.request
base, limit, cond, out = sys.argv[1], float(sys.argv[2]), sys.argv[3], sys.argv[4]
end = time.time() + limit
while True:
    body = urllib.request.urlopen(base + "/api/v1/status", timeout=5).read()
    open(out + "/body", "wb").write(body)
    d = json.loads(body)
    if eval(cond):
        open(out + "/when", "w").write(repr(time.time()))
        sys.exit(0)
    if time.time() > end:
        sys.exit(1)
    time.sleep(0.02)
PY
wait_status() { python3 "$tmp/poll.py" "$base" "$1" "$2" "$tmp"; }

# ---- start refusals of rig mode (exit 2: bad input; 1: a port in use) ------------------------
expect 2 "speed: must be 1 with source = rig (a rig runs in real time), got 4" \
    "$D" --source rig --speed 4 --port 0 --db "$tmp/x.db" --check-config
expect 2 "udp_listen: only with source = rig" \
    "$D" --udp-listen 127.0.0.1:0 --port 0 --db "$tmp/x.db" --check-config
expect 2 "command_udp: expected HOST:PORT (PORT 1..65535), got '127.0.0.1:0'" \
    "$D" --source rig --command-udp 127.0.0.1:0 --port 0 --db "$tmp/x.db" --check-config
python3 -c "
import socket, time, os
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(('127.0.0.1', 0))
open('$tmp/busy_port', 'w').write(str(s.getsockname()[1]))
for _ in range(200):
    if os.path.exists('$tmp/busy_done'): break
    time.sleep(0.05)
" &
busy=$!
pids="$pids $busy"
for _ in $(seq 100); do [ -s "$tmp/busy_port" ] && break; sleep 0.05; done
expect 1 "udp_listen: cannot listen on 127.0.0.1:$(cat "$tmp/busy_port"): Address already in use" \
    "$D" --source rig --udp-listen "127.0.0.1:$(cat "$tmp/busy_port")" --port 0 --db "$tmp/x.db" --check-config
touch "$tmp/busy_done"
wait "$busy" 2>/dev/null
[ ! -e "$tmp/x.db" ] && ok || bad "a refused start left a database"
expect 0 "" "$D" --source rig --port 0 --db "$tmp/x.db" --check-config
grep -q "configuration ok (.*, source rig)" "$tmp/out" && ok || bad "check-config (rig): $(cat "$tmp/out")"

# ---- the command's receiver: one line per datagram into $tmp/cmds -------------------------------
cat >"$tmp/receiver.py" <<'PY'
import os, socket, sys, time
tmp = sys.argv[1]
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
s.settimeout(0.1)
open(tmp + "/rx_port.tmp", "w").write(str(s.getsockname()[1]))
os.rename(tmp + "/rx_port.tmp", tmp + "/rx_port")
end = time.time() + 60
with open(tmp + "/cmds", "w") as out:
    while time.time() < end and not os.path.exists(tmp + "/stop"):
        try:
            d = s.recv(65536)
        except socket.timeout:
            continue
        out.write(d.decode() + "\n")
        out.flush()
PY
python3 "$tmp/receiver.py" "$tmp" &
pids="$pids $!"
for _ in $(seq 100); do [ -s "$tmp/rx_port" ] && break; sleep 0.05; done
rx=$(cat "$tmp/rx_port")

# ---- the rig daemon -------------------------------------------------------------------------
cat >"$tmp/rig.conf" <<EOF
source = rig
rig_max_age_s = 0.1
ingest_max_body_mb = 1
channel.T_in_kNm = shaft_in_torque_Nm scale=1000 min=-20000 max=20000
channel.estop = ignore
EOF
"$D" --config "$tmp/rig.conf" --port 0 --db "$tmp/rig.db" --token-file "$tmp/tokens" \
    --udp-listen 127.0.0.1:0 --command-udp "127.0.0.1:$rx" 2>"$tmp/log" &
pid=$!
pids="$pids $pid"
if ! wait_ready "$tmp/log"; then
    bad "rig daemon did not become ready: $not_ready"
    finish
    exit 1
fi
udp=$(sed -n 's|.*udp: listening on 127.0.0.1:\([0-9]*\) .*|\1|p' "$tmp/log" | head -1)
[ -n "$udp" ] && ok || bad "no 'udp: listening on' line: $(head -5 "$tmp/log")"

req 200 GET /api/v1/status
json "assert d['source'] == 'rig' and d['rig']['stale'] is True and 'measurements_stale' in d['alarms']"
json "assert d['controller']['fallback'] is True and d['controller']['reason'] == 't: no sample yet'"
json "assert d['rig']['udp']['datagrams'] == 0 and d['rig']['command_out']['target'] == '127.0.0.1:$rx'"
req 200 GET /metrics
body_has 'torsiond_source_info{source="rig"} 1'
body_has 'torsiond_measurements_stale 1'
body_has 'torsiond_measurement_age_seconds +Inf'
if command -v promtool >/dev/null 2>&1; then
    promtool check metrics <"$tmp/body" >"$tmp/pt" 2>&1 && ok || bad "promtool check metrics: $(cat "$tmp/pt")"
fi
req 200 GET /api/v1/command
json "assert d['source'] == 'rig' and d['seq'] > 0 and d['fallback'] is True and d['sample_t'] is None and d['mode'] == 'semi-active' and d['damping_Nspm'] > 0"

# ---- POST /api/v1/ingest ----------------------------------------------------------------------
# one clock reading for both (two python3 start-ups can be seconds apart on a loaded machine,
# and the "older" sample below must be older than this one)
now_ns=$(python3 -c "import time; print(time.time_ns())")
now_s=$(python3 -c "print('%.6f' % ($now_ns / 1e9))") # the same instant: a python3 start can take over 1 s here
lp="torsion,rig=r1 housing_torque_Nm=111.5,T_in_kNm=0.15,estop=false $now_ns"
# who may
req 401 POST /api/v1/ingest --data-binary "$lp"
req 403 POST /api/v1/ingest -H "$RO" --data-binary "$lp"
body_has "token 'viewer' is read-only"
req "$STORED" POST /api/v1/ingest -H "$IN" --data-binary "$lp"
req "$STORED" POST /api/v1/ingest -H "$RW" --data-binary "$lp"
req 403 PUT /api/v1/setpoints -H "$IN" -d '{"damping_mode":"off"}'
body_has "token 'daq' may only send measurements (POST /api/v1/ingest)"
# the well-formed batch reached the newest values, through the map (kN m -> N m)
req 200 GET /api/v1/status -H "$IN"
json "c=d['channels']; assert c['housing_torque_Nm'] == 111.5 and c['shaft_in_torque_Nm'] == 150, c"
# the three formats, told apart by Content-Type
# (each later than the one before: the newest time stamp of a channel wins)
t1=$(python3 -c "print('%.6f' % ($now_s + 0.01))")
t2=$(python3 -c "print('%.6f' % ($now_s + 0.02))")
t3=$(python3 -c "print('%.6f' % ($now_s + 0.03))")
req "$STORED" POST "/api/v1/ingest?precision=s" -H "$IN" -H 'Content-Type: text/plain' \
    --data-binary "torsion housing_torque_Nm=112 $(python3 -c "print(int($now_s) - 1)")"
req 200 GET /api/v1/status
json "assert d['channels']['housing_torque_Nm'] == 111.5, d['channels']" # older: not the newest
req "$STORED" POST /api/v1/ingest -H "$IN" -H 'Content-Type: text/csv' \
    --data-binary "$(printf 't,housing_torque_Nm,T_in_kNm\n%s,113,0.2\n' "$t1")"
req 200 GET /api/v1/status
json "c=d['channels']; assert c['housing_torque_Nm'] == 113 and c['shaft_in_torque_Nm'] == 200, c"
req "$STORED" POST /api/v1/ingest -H "$IN" -H 'Content-Type: application/json' \
    --data-binary "[{\"t\": $t2, \"housing_torque_Nm\": 114}]"
req "$STORED" POST /api/v1/ingest -H "$IN" -H 'Content-Type: application/json' \
    --data-binary "{\"t0\": $t3, \"rate_hz\": 1000, \"channels\": {\"motor_speed_rpm\": [1465, 1466]}}"
req 200 GET /api/v1/status
json "c=d['channels']; assert c['housing_torque_Nm'] == 114 and c['motor_speed_rpm'] == 1466, c"
# refusals name the line (or JSON path) and the field; nothing of them is taken
req 400 POST /api/v1/ingest -H "$IN" --data-binary "$(printf 'torsion housing_torque_Nm=1 %s\ntorsion housing_torque_Nm=NaN %s' "$now_ns" "$now_ns")"
body_has "line 2: field housing_torque_Nm: NaN is not a finite number"
req 400 POST /api/v1/ingest -H "$IN" --data-binary "torsion housing_torque_Nm=inf $now_ns"
body_has "line 1: field housing_torque_Nm"
req 400 POST /api/v1/ingest -H "$IN" --data-binary "torsion T_in_kNm=30 $now_ns"
body_has "out of [-20000, 20000]"
req 400 POST /api/v1/ingest -H "$IN" --data-binary "torsion housing_torque_Nm=1 1900000000000000000"
body_has "line 1: timestamp 1900000000000000000 ns is"
body_has "in the future (at most 60 s)"
req 400 POST /api/v1/ingest -H "$IN" --data-binary "torsion housing_torque_Nm=1 1000000000000000000"
body_has "in the past (at most 86400 s)"
req 400 POST /api/v1/ingest -H "$IN" -H 'Content-Type: text/csv' \
    --data-binary "$(printf 't,housing_torque_Nm,T_in_kNm\n%s,1,2\n%s,1\n' "$now_s" "$now_s")"
body_has "line 3: 2 cells, the header has 3"
req 400 POST /api/v1/ingest -H "$IN" -H 'Content-Type: application/json' \
    --data-binary "[{\"t\": $now_s, \"housing_torque_Nm\": \"lots\"}]"
body_has "[0].housing_torque_Nm"
req 400 POST /api/v1/ingest -H "$IN" --data-binary "torsion housing_torque_Nm 1"
body_has "line 1"
req 400 POST "/api/v1/ingest?precision=minutes" -H "$IN" --data-binary "$lp"
body_has "precision"
req 415 POST /api/v1/ingest -H "$IN" -H 'Content-Type: text/xml' --data-binary "$lp"
json "assert d['error']['code'] == 'unsupported_media_type' and 'text/xml' in d['error']['message']"
python3 -c "print('torsion housing_torque_Nm=1 $now_ns\n' * 40000, end='')" >"$tmp/big.lp"
req 413 POST /api/v1/ingest -H "$IN" --data-binary "@$tmp/big.lp"
body_has "body larger than 1048576 bytes"
req 200 GET /api/v1/status
json "assert d['channels']['housing_torque_Nm'] == 114, d['channels']" # none of the refused
json "r=d['rig']['ingest']['refused']; assert r['value'] >= 4 and r['syntax'] >= 1 and r['media'] == 1, r"
req 404 GET /api/v1/ingest/write
req 405 GET /api/v1/ingest

# ---- what a rig refuses, and what works as in the simulation ---------------------------------
req 409 POST /api/v1/scenario -H "$RW" -d '{"action":"startup"}'
body_has "scenario: the rig's load and start-ups are the rig's (source = rig)"
req 409 POST /api/v1/scenario -H "$RW" -d '{"load":{"k":0.425}}'
req 409 PUT /api/v1/setpoints -H "$RW" -d '{"load":{"k":0.425}}'
body_has "setpoints.load: the rig's load and start-ups are the rig's (source = rig)"
req 409 PUT /api/v1/setpoints -H "$RW" -d '{"speed_factor":2}'
body_has "setpoints.speed_factor: the rig runs in real time"
req 200 PUT /api/v1/setpoints -H "$RW" -d '{"epsilon":3.5}'
json "assert d['epsilon'] == 3.5 and d['damping_mode'] == 'semi-active'"

# ---- UDP in, the controller on it, the command out ----------------------------------------------
cat >"$tmp/sender.py" <<'PY'
import os, socket, sys, time
port, tmp, tag = int(sys.argv[1]), sys.argv[2], sys.argv[3]
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.connect(("127.0.0.1", port))
angle, n, end = 0.001, 0, time.time() + 20
with open(tmp + "/sent_" + tag, "w") as log:
    while time.time() < end and not os.path.exists(tmp + "/pause_" + tag):
        angle += 1e-6
        t = time.time_ns()
        s.send(("torsion housing_torque_Nm=120,housing_angle_rad=%.9f,motor_speed_rpm=1465,"
                "tool_speed_rpm=344.7,T_in_kNm=0.143,shaft_out_torque_Nm=608,damping_Nspm=1125,"
                "oil_temp_C=40 %d\n" % (angle, t)).encode())
        n += 1
        if n % 100 == 0:
            log.write("%d %d\n" % (n, t))
            log.flush()
        time.sleep(0.001)
open(tmp + "/last_" + tag, "w").write(repr(t * 1e-9))
PY
python3 "$tmp/sender.py" "$udp" "$tmp" a &
sender=$!
pids="$pids $sender"
wait_status 3 "d['rig']['stale'] is False and d['controller']['fallback'] is False" && ok ||
    bad "UDP samples did not bring the controller out of fallback: $(head -c 600 "$tmp/body")"
json "c=d['channels']; assert c['housing_torque_Nm'] == 120 and c['shaft_in_torque_Nm'] == 143 and c['tool_speed_rpm'] == 344.7, c"
json "assert 'measurements_stale' not in d['alarms'] and 0 <= d['rig']['housing_age_s'] < 0.1, d['alarms']"
json "u=d['rig']['udp']; assert u['datagrams'] > 50 and u['bad'] == 0 and u['dropped'] == u['datagrams'] - u['accepted'], u"
json "assert 'oil_temp_C' in d['rig']['unknown_channels'], d['rig']"
json "c=d['command']; assert c['fallback'] is False and c['sample_t'] > $now_s and c['seq'] > 0, c"
# bad datagrams are counted, the rest go on
python3 -c "
import socket; s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.sendto(b'torsion housing_torque_Nm=\"x\"\n', ('127.0.0.1', $udp))"
wait_status 2 "d['rig']['udp']['bad'] == 1" && ok || bad "a bad datagram was not counted: $(head -c 400 "$tmp/body")"
# the command datagrams: the line protocol of docs/rig.md, about one a period
sleep 0.3
python3 - "$tmp/cmds" <<'PY' && ok || bad "command datagrams: $(tail -3 "$tmp/cmds")"
import re, sys
lines = [l for l in open(sys.argv[1]).read().split("\n") if l]
assert len(lines) > 300, len(lines)
seqs, fresh, ages = [], 0, []
for l in lines:
    m = re.match(r"^torsion_command damping_Nspm=([^,]+),fallback=([01])i(,sample_t=([^,]+))?(,ctl_t=([^,]+))?,seq=(\d+)i (\d+)$", l)
    assert m, l
    seqs.append(int(m.group(7)))
    if m.group(2) == "0" and m.group(4):
        age = int(m.group(8)) * 1e-9 - float(m.group(4))
        assert abs(age) < 0.1, l  # the sample is at most rig_max_age_s old
        ages.append(age)
        fresh += 1
assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
assert fresh > 100, fresh
ages.sort()
# a figure, not a check: docs/rig.md quotes it
print("rig: %d command datagrams; the housing sample's age at its period: median %.2f ms, "
      "p99 %.2f ms, max %.2f ms" % (len(lines), 1e3 * ages[len(ages) // 2],
                                     1e3 * ages[int(0.99 * (len(ages) - 1))], 1e3 * ages[-1]))
PY
req 200 GET /metrics
body_has 'torsiond_udp_datagrams_total{result="bad"} 1'
python3 -c "
import re, sys
t = open('$tmp/body').read()
sent = int(re.search(r'torsiond_command_datagrams_total\{result=\"sent\"\} (\d+)', t).group(1))
assert sent > 300, sent" && ok || bad "/metrics: too few command datagrams sent"
# an unknown channel is reported once, however many datagrams carry it
n=$(grep -c "unknown channel 'oil_temp_C'" "$tmp/log")
[ "$n" = 1 ] && ok || bad "unknown channel logged $n times"

# ---- the watchdog: samples stop, the controller falls back; they flow again, it recovers -----------
# the poller runs before the samples stop (a python3 start-up can take 0.5 s here)
wait_status 5 "d['controller']['fallback'] is True and 'measurements_stale' in d['alarms']" &
poller=$!
sleep 1 # the poller is polling: the controller is not in fallback yet
touch "$tmp/pause_a"
wait "$sender" 2>/dev/null
wait "$poller" && ok || bad "no fallback within rig_max_age_s + slack: $(head -c 600 "$tmp/body")"
# from the last datagram sent: rig_max_age_s (0.1 s) and 0.9 s of slack for the HTTP poll
# (a python3 poller on a loaded machine took 0.6 s once; the watchdog's own timing, within
# stale_s and a few periods, is test_engine's test_rig_mode)
python3 -c "dt = float(open('$tmp/when').read()) - float(open('$tmp/last_a').read()); assert 0.1 <= dt < 1.0, dt" &&
    ok || bad "fallback $(python3 -c "print(float(open('$tmp/when').read()) - float(open('$tmp/last_a').read()))") s after the last sample"
json "assert d['controller']['reason'].startswith('t: the sample is') and d['rig']['stale'] is True, d['controller']"
req 200 GET /api/v1/command
json "assert d['fallback'] is True and d['reason'].startswith('t: the sample is')"
python3 "$tmp/sender.py" "$udp" "$tmp" b &
sender=$!
pids="$pids $sender"
wait_status 3 "d['controller']['fallback'] is False and 'measurements_stale' not in d['alarms']" && ok ||
    bad "no recovery once samples flowed again: $(head -c 600 "$tmp/body")"
touch "$tmp/pause_b"
wait "$sender" 2>/dev/null
# the episode is on record (events are committed within 0.2 s)
sleep 0.5
req 200 GET "/api/v1/events?limit=1000"
json "k=[(e['kind'], e['message']) for e in d['events']]; assert any(x == 'alarm' and 'measurements stale: the housing sample is' in m for x, m in k) and any(x == 'recovered' and m == 'measurements fresh again' for x, m in k) and any(x == 'unknown_channel' and 'oil_temp_C' in m for x, m in k), k"

kill "$pid"
wait "$pid" 2>/dev/null
grep -q "stopped cleanly" "$tmp/log" && ok || bad "rig daemon did not stop cleanly: $(tail -3 "$tmp/log")"

# ---- the route in simulation mode --------------------------------------------------------------
"$D" --port 0 --db "$tmp/sim.db" --token-file "$tmp/tokens" 2>"$tmp/simlog" &
sim=$!
pids="$pids $sim"
if wait_ready "$tmp/simlog"; then
    req 501 POST /api/v1/ingest -H "$IN" --data-binary "$lp"
    body_has "ingest: source = simulation; start torsiond with --source rig"
    req 200 GET /api/v1/command
    json "assert d['source'] == 'simulation' and d['fallback'] is False and d['sample_t'] > 0"
    req 200 GET /api/v1/status
    json "assert 'rig' not in d and d['command']['seq'] > 0"
else
    bad "simulation daemon did not become ready: $not_ready"
fi
kill "$sim"
wait "$sim" 2>/dev/null

finish
