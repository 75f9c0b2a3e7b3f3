#!/bin/sh
# torsiond's MQTT against a real mosquitto broker started here on a free
# loopback port: a recorded run replayed onto the ingest topic (torsion
# replay --mqtt) is stored exactly (GET /api/v1/raw against the CSV), the
# commands arrive on the command topic at QoS 1 in line protocol and follow
# the measurements, the status arrives retained about once a second, a
# malformed payload is refused and counted while the flow goes on; the
# broker killed: a reported state (disconnected, last_error) while HTTP
# ingest goes on; the broker back on its port: reconnected, the flow
# resumes. Then the simulation's command and status over MQTT, a clean
# shutdown, and the start's refusals of bad mqtt_* keys (exit 2, the key
# named). Skipped, saying why, without the mosquitto binaries.
set -u
. "$(dirname "$0")/lib.sh"
D=${TORSIOND:-build/torsiond}
PY=$(python3 -c 'import sys; print(sys.executable)')
MOSQ=$(command -v mosquitto || echo /usr/sbin/mosquitto)
if [ ! -x "$MOSQ" ] || ! command -v mosquitto_sub >/dev/null 2>&1 || ! command -v mosquitto_pub >/dev/null 2>&1; then
    echo "test_rig_mqtt: skipped: needs mosquitto and mosquitto_sub/_pub (scripts/deps.sh check installs them)"
    finish
    exit $?
fi
pids=""
trap 'for p in $pids; do kill "$p" 2>/dev/null; done; sleep 0.2; [ -n "${KEEP:-}" ] && cp -r "$tmp" /tmp/keep-mqtt; rm -rf "$tmp"' EXIT
# stop PID: TERM, and KILL if it is still there after 5 s (a mosquitto_sub once
# sat through TERM on a loaded machine and the wait hung the suite)
stop() {
    kill "$1" 2>/dev/null
    for _ in $(seq 50); do kill -0 "$1" 2>/dev/null || break; sleep 0.1; done
    kill -KILL "$1" 2>/dev/null
    wait "$1" 2>/dev/null
}
free_port() { $PY -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
printf 'ops %s rw\ndaq %s ingest\n' rw-secret-token-0123 daq-secret-token-0123 >"$tmp/tokens"
chmod 600 "$tmp/tokens"
IN="Authorization: Bearer daq-secret-token-0123"

# the broker on $mport (picked once, kept across its restart); sets $mpid
broker() {
    printf 'listener %s 127.0.0.1\nallow_anonymous true\npersistence false\nlog_dest stdout\n' \
        "$mport" >"$tmp/mosquitto.conf"
    "$MOSQ" -c "$tmp/mosquitto.conf" >>"$tmp/mosquitto.log" 2>&1 &
    mpid=$!; pids="$pids $mpid"
    for _ in $(seq 100); do
        $PY -c "import socket; socket.create_connection(('127.0.0.1', $mport), 0.2)" 2>/dev/null && return 0
        kill -0 "$mpid" 2>/dev/null || break
        sleep 0.05
    done
    return 1
}
started=0
for _ in 1 2 3; do
    mport=$(free_port)
    : >"$tmp/mosquitto.log"
    broker && { started=1; break; }
done
[ "$started" = 1 ] || { bad "mosquitto did not start: $(tail -3 "$tmp/mosquitto.log")"; finish; exit 1; }
ok

# wait_status SECONDS CONDITION-ON-d: polls the status every 20 ms in one python3 process; the
# last document in $tmp/body
cat >"$tmp/poll.py" <<'PY'
import json, sys, time, urllib.request
base, limit, cond, out = sys.argv[1], float(sys.argv[2]), sys.argv[3], sys.argv[4]
end = time.time() + limit
while True:
    body = urllib.request.urlopen(base + "/api/v1/status", timeout=5).read()
    open(out + "/body", "wb").write(body)
    d = json.loads(body)
    if eval(cond):
        sys.exit(0)
    if time.time() > end:
        sys.exit(1)
    time.sleep(0.02)
PY
wait_status() { $PY "$tmp/poll.py" "$base" "$1" "$2" "$tmp" && ok || bad "status: not within $1 s: $2: $(head -c 600 "$tmp/body")"; }
json() { $PY -c "import json; d=json.load(open('$tmp/body')); assert $1, d" 2>"$tmp/perr" && ok || bad "$1: $(tail -c 400 "$tmp/perr")"; }
# sub NAME TOPIC: a subscriber at QoS 1 writing "unix_s topic qos retain payload" lines to
# $tmp/NAME.sub; sets $spid once it is subscribed (a retained status arrives at once)
sub() {
    : >"$tmp/$1.sub"
    mosquitto_sub -h 127.0.0.1 -p "$mport" -q 1 -t "$2" -F '%U %t %q %r %p' >"$tmp/$1.sub" 2>"$tmp/$1.suberr" &
    spid=$!; pids="$pids $spid"
    sleep 0.5
}

# ---- rig mode with all three topics ---------------------------------------------------------
cat >"$tmp/rig.conf" <<EOF
source = rig
port = 0
db = $tmp/rig.db
token_file = $tmp/tokens
mqtt_port = $mport
mqtt_client_id = torsiond-test
mqtt_ingest_topic = rig/r1/#
mqtt_ingest_qos = 1
mqtt_command_topic = torsiond/r1/command
mqtt_status_topic = torsiond/r1/status
mqtt_backoff_min_s = 0.1
mqtt_backoff_max_s = 0.4
mqtt_keepalive_s = 5
rig_max_age_s = 0.2
EOF
expect 0 "" "$D" --config "$tmp/rig.conf" --check-config
grep -q "configuration ok" "$tmp/out" && ok || bad "--check-config: $(cat "$tmp/out")"
sub all 'torsiond/r1/#'
allpid=$spid
"$D" --config "$tmp/rig.conf" 2>"$tmp/rig.log" &
dpid=$!; pids="$pids $dpid"
wait_ready "$tmp/rig.log" && ok || bad "torsiond (rig, MQTT) not ready: $not_ready"
wait_status 5 "d['mqtt']['state']=='connected' and d['mqtt']['subscribed']"
json "d['mqtt']['broker']=='127.0.0.1:$mport' and d['mqtt']['ingest_topic']=='rig/r1/#' and d['mqtt']['last_error'] is None"
json "d['rig']['command_out'] is None" # the command sender runs for MQTT, no datagrams (no command_udp)

# a 2 s run at 1 kHz onto the ingest topic, paced and stamped from now: the controller runs on
# it as it arrives
"$T" simulate --duration 2 --out "$tmp/run.csv" 2>/dev/null || { bad "torsion simulate"; finish; exit 1; }
expect 0 "acknowledged 201 messages, 20010 samples (PUBACK)" \
    timeout 60 "$T" replay "$tmp/run.csv" --mqtt "127.0.0.1:$mport" --topic rig/r1/lp --batch 10 --json
replay_end=$(date +%s)
t0=$($PY -c "import json; print(json.load(open('$tmp/out'))['offset_ns'] / 1e9)")
from=${t0%.*}
wait_status 10 "d['rig']['ingest']['stored']==20010 and d['storage']['ingest']['stored']==20010 and d['storage']['ingest']['queued_samples']==0"
json "d['mqtt']['msgs_in']==201 and d['mqtt']['msgs_refused']==0 and d['rig']['ingest']['batches']==201 and d['rig']['ingest']['dropped']==0"

# stored exactly: every sample of two channels read back (GET /api/v1/raw) equals the CSV's
# value as float32, at its time to the ms
for ch in housing_torque_Nm shaft_in_torque_Nm; do
    curl -s "$base/api/v1/raw?channel=$ch&from=$from&to=$((from + 4))&limit=100000" >"$tmp/raw.json"
    $PY - "$tmp/run.csv" "$tmp/raw.json" "$ch" "$t0" <<'PY' && ok || bad "stored $ch differs from the CSV"
import csv, json, struct, sys
f32 = lambda x: struct.unpack('f', struct.pack('f', float(x)))[0]
rows = list(csv.DictReader(open(sys.argv[1])))
raw = json.load(open(sys.argv[2]))
ch, t0 = sys.argv[3], float(sys.argv[4])
assert raw['count'] == len(rows) == 2001 and raw['next_cursor'] is None, (raw['count'], len(rows))
for r, t, v in zip(rows, raw['t'], raw['v']):
    assert abs(t - (t0 + float(r['t']))) < 2e-6, (r['t'], t)
    assert f32(v) == f32(r[ch]), (r['t'], r[ch], v)
PY
done

# commands: QoS 1, not retained, line protocol; during the replay the controller ran on the
# measurements (no fallback) and its command followed them
$PY - "$tmp/all.sub" "$t0" "$replay_end" <<'PY' && ok || bad "commands on torsiond/r1/command"
import re, sys
t0, end = float(sys.argv[2]), float(sys.argv[3])
lp = re.compile(r'^torsion_command damping_Nspm=([-0-9.e+]+),fallback=([01])i(?:,sample_t=([0-9.e+]+))?(?:,ctl_t=([-0-9.e+]+))? ([0-9]+)$')
cmds = []
for line in open(sys.argv[1]):
    ts, topic, qos, retain, payload = line.rstrip('\n').split(' ', 4)
    if topic != 'torsiond/r1/command':
        continue
    assert qos == '1' and retain == '0', line
    m = lp.match(payload)
    assert m, payload
    cmds.append((float(m.group(1)), m.group(2), m.group(3) and float(m.group(3)), int(m.group(5))))
live = [c for c in cmds if c[1] == '0' and c[2] and t0 <= c[2] <= t0 + 2.1]
assert len(cmds) > 1000, len(cmds)
assert len(live) > 500, 'commands on live measurements: %d of %d' % (len(live), len(cmds))
assert len({round(c[0], 6) for c in live}) > 10, 'the command did not follow the measurements'
assert all(abs(c[3] / 1e9 - end) < 60 for c in cmds), 'command times off the clock' 
PY

# the status: a document like GET /api/v1/status about once a second, retained for a consumer
# that subscribes later
$PY - "$tmp/all.sub" <<'PY' && ok || bad "status on torsiond/r1/status"
import json, sys
ts = []
for line in open(sys.argv[1]):
    t, topic, qos, retain, payload = line.rstrip('\n').split(' ', 4)
    if topic == 'torsiond/r1/status':
        d = json.loads(payload)
        assert d['source'] == 'rig' and d['mqtt']['state'] == 'connected', payload[:200]
        ts.append(float(t))
gaps = sorted(b - a for a, b in zip(ts, ts[1:]))
assert len(ts) >= 3, ts
assert 0.8 < gaps[len(gaps) // 2] < 1.3, gaps
PY
mosquitto_sub -h 127.0.0.1 -p "$mport" -t torsiond/r1/status -C 1 -W 5 -F '%r %p' >"$tmp/late.sub" 2>&1
$PY -c "
import json
r, p = open('$tmp/late.sub').read().split(' ', 1)
assert r == '1' and json.loads(p)['source'] == 'rig', (r, p[:100])" && ok || bad "a late subscriber gets no retained status: $(head -c 200 "$tmp/late.sub")"

# a malformed payload is refused and counted; the flow goes on (line protocol and JSON by topic)
mosquitto_pub -h 127.0.0.1 -p "$mport" -q 1 -t rig/r1/lp -m 'torsion housing_torque_Nm=abc' && ok || bad "mosquitto_pub"
wait_status 5 "d['mqtt']['msgs_refused']==1 and d['rig']['ingest']['refused']['syntax']==1"
now=$(date +%s)
mosquitto_pub -h 127.0.0.1 -p "$mport" -q 1 -t rig/r1/lp -m "torsion housing_torque_Nm=410.5,shaft_in_torque_Nm=120.25 ${now}000000000"
mosquitto_pub -h 127.0.0.1 -p "$mport" -q 1 -t rig/r1/json -m "{\"t0\":$now.5,\"rate_hz\":1000,\"channels\":{\"housing_torque_Nm\":[7.5,8.5]}}"
# rig.ingest.stored counts what the hub handed to the writer's queue; the rows are in the file
# once the writer has no ingested samples queued
wait_status 5 "d['rig']['ingest']['stored']==20014 and d['mqtt']['msgs_in']==204 and d['mqtt']['msgs_refused']==1 and d['storage']['ingest']['stored']==20014 and d['storage']['ingest']['queued_samples']==0"
curl -s "$base/api/v1/raw?channel=housing_torque_Nm&from=$now&to=$((now + 1))" >"$tmp/raw.json"
$PY -c "
import json; d=json.load(open('$tmp/raw.json'))
assert d['t']==[$now, $now.5, $now.501] and d['v']==[410.5, 7.5, 8.5], d" && ok || bad "the later messages not stored: $(cat "$tmp/raw.json")"
curl -s "$base/metrics" >"$tmp/metrics"
for m in '# TYPE torsiond_mqtt_connected gauge' 'torsiond_mqtt_connected 1' \
    'torsiond_mqtt_messages_total{result="accepted"} 203' 'torsiond_mqtt_messages_total{result="refused"} 1' \
    '# HELP torsiond_mqtt_commands_total' '# TYPE torsiond_mqtt_reconnects_total counter' 'torsiond_mqtt_reconnects_total 0'; do
    grep -qF -- "$m" "$tmp/metrics" && ok || bad "/metrics lacks '$m'"
done
grep -q '^torsiond_mqtt_commands_total{result="out"} [1-9]' "$tmp/metrics" && ok || bad "/metrics: no commands out"
grep -q 'mqtt: rig/r1/lp: .* refused' "$tmp/rig.log" && ok || bad "the refusal is not logged: $(grep mqtt "$tmp/rig.log" | tail -3)"

# the broker killed: a reported state, the daemon keeps running and storing HTTP ingest
stop "$allpid"
stop "$mpid"
wait_status 5 "d['mqtt']['state']!='connected' and d['mqtt']['last_error'] is not None and d['mqtt']['disconnects']==1"
json "'connection lost' in d['mqtt']['last_error'] or 'Connection refused' in d['mqtt']['last_error']"
sleep 1
wait_status 2 "d['mqtt']['state'] in ('disconnected', 'connecting') and 'Connection refused' in d['mqtt']['last_error'] and d['mqtt']['down_since'] is not None"
now=$(date +%s)
code=$(curl -s -o "$tmp/post" -w '%{http_code}' -H "$IN" -H 'Content-Type: text/plain' \
    --data-binary "torsion housing_torque_Nm=99.5 $((now + 1))000000000" "$base/api/v1/ingest")
[ "$code" = 200 ] && ok || bad "HTTP ingest with the broker down: $code $(cat "$tmp/post")"
wait_status 5 "d['rig']['ingest']['stored']==20015 and d['mqtt']['cmds_dropped']>0"
curl -s "$base/metrics" | grep -qx 'torsiond_mqtt_connected 0' && ok || bad "/metrics: connected not 0 with the broker down"
kill -0 "$dpid" 2>/dev/null && ok || bad "torsiond died with the broker"

# the broker back on its port: reconnected, the flow resumes
broker && ok || bad "mosquitto did not restart on $mport: $(tail -3 "$tmp/mosquitto.log")"
wait_status 5 "d['mqtt']['state']=='connected' and d['mqtt']['subscribed'] and d['mqtt']['reconnects']==1 and d['mqtt']['down_since'] is None"
sub again 'torsiond/r1/command'
t1=$(($(date +%s) - 1))
expect 0 "acknowledged 5 messages, 2000 samples (PUBACK)" \
    timeout 60 "$T" replay "$tmp/run.csv" --mqtt "127.0.0.1:$mport" --topic rig/r1/lp --batch 40 --rows 200 --t0 "$t1"
wait_status 5 "d['rig']['ingest']['stored']==22015 and d['mqtt']['msgs_in']==209"
sleep 0.3
[ "$(grep -c ' torsiond/r1/command 1 0 torsion_command damping_Nspm=' "$tmp/again.sub")" -gt 100 ] && ok ||
    bad "no commands after the reconnect: $(wc -l <"$tmp/again.sub") lines"
curl -s "$base/metrics" | grep -qx 'torsiond_mqtt_reconnects_total 1' && ok || bad "/metrics: reconnects not 1"
stop "$spid"

# a clean shutdown stops the client (DISCONNECT) before the hub
kill -TERM "$dpid"; wait "$dpid"; rc=$?
[ "$rc" = 0 ] && ok || bad "torsiond exit $rc at SIGTERM"
grep -q 'mqtt: client for 127.0.0.1:'"$mport"' stopped' "$tmp/rig.log" && grep -q 'stopped cleanly' "$tmp/rig.log" && ok ||
    bad "no clean stop: $(tail -3 "$tmp/rig.log")"

# ---- the simulation: command and status over MQTT (the ingest topic is rig mode's) -----------
sub sim 'torsiond/sim/#'
cat >"$tmp/sim.conf" <<EOF
port = 0
db = $tmp/sim.db
mqtt_port = $mport
mqtt_command_topic = torsiond/sim/command
mqtt_command_format = json
mqtt_status_topic = torsiond/sim/status
EOF
"$D" --config "$tmp/sim.conf" 2>"$tmp/sim.log" &
dpid=$!; pids="$pids $dpid"
wait_ready "$tmp/sim.log" && ok || bad "torsiond (simulation, MQTT) not ready: $not_ready"
wait_status 5 "d['mqtt']['state']=='connected' and d['mqtt']['status_out']>=2 and d['mqtt']['cmds_out']>500 and d['mqtt']['ingest_topic'] is None"
json "d['mqtt']['subscribed']==False and 'rig' not in d"
stop "$dpid"
stop "$spid"
$PY - "$tmp/sim.sub" <<'PY' && ok || bad "the simulation's command and status over MQTT"
import json, sys
cmds, status = [], []
for line in open(sys.argv[1]):
    t, topic, qos, retain, payload = line.rstrip('\n').split(' ', 4)
    d = json.loads(payload)
    (cmds if topic == 'torsiond/sim/command' else status).append(d)
assert len(cmds) > 500 and len(status) >= 2, (len(cmds), len(status))
assert all(set(c) == {'t', 't_ns', 'damping_Nspm', 'fallback', 'sample_t', 'ctl_t'} for c in cmds)
assert all(not c['fallback'] and abs(c['sample_t'] - c['t']) < 1 for c in cmds[100:]), cmds[100]
assert len({c['damping_Nspm'] for c in cmds}) > 10
assert status[-1]['source'] == 'simulation' and status[-1]['mqtt']['command_topic'] == 'torsiond/sim/command'
PY

# ---- refusals: the key named, exit 2, nothing started -----------------------------------------
expect 2 "mqtt_ingest_topic: only with source = rig" \
    "$D" --port 0 --db "$tmp/x.db" --config "$tmp/rig.conf" --source simulation
expect 2 "mqtt_ingest_topic: only with source = rig" \
    "$D" --port 0 --db "$tmp/x.db" --config "$tmp/rig.conf" --source simulation --check-config
bad_key() { # bad_key 'key = value' MESSAGE
    { grep -v "^${1%% *} " "$tmp/rig.conf"; echo "$1"; } >"$tmp/bad.conf"
    expect 2 "$2" "$D" --config "$tmp/bad.conf" --db "$tmp/x.db" --check-config
}
bad_key 'mqtt_port = 70000' 'mqtt_port: 70000 is out of [1, 65535]'
bad_key 'mqtt_port = 18x' "mqtt_port: expected a whole number in decimal digits, got '18x'"
bad_key 'mqtt_keepalive_s = 2' 'mqtt_keepalive_s: 2 is out of [5, 65535]'
bad_key 'mqtt_ingest_qos = 2' 'mqtt_ingest_qos: 2: must be 0 or 1'
bad_key 'mqtt_ingest_format = xml' "mqtt_ingest_format: expected auto, lp or json, got 'xml'"
bad_key 'mqtt_command_format = auto' "mqtt_command_format: expected lp or json, got 'auto'"
bad_key 'mqtt_ingest_topic = rig/#/x' 'mqtt_ingest_topic: "rig/#/x" is not a valid subscription'
bad_key 'mqtt_command_topic = torsiond/+/command' 'mqtt_command_topic: "torsiond/+/command" is not a valid topic to publish to'
bad_key 'mqtt_backoff_max_s = 0.05' 'mqtt_backoff_max_s: 0.05 is out of [mqtt_backoff_min_s = 0.1, 3600]'
bad_key 'mqtt_tls_cert_file = /etc/hostname' 'mqtt_tls_cert_file and mqtt_tls_key_file: give both or neither'
bad_key 'mqtt_tls_ca_file = /nonexistent/ca.pem' 'mqtt_tls_ca_file: /nonexistent/ca.pem: No such file or directory'
bad_key 'mqtt_hots = 127.0.0.1' "unknown key 'mqtt_hots'"
printf 'torsiond:secret\n' >"$tmp/creds"
chmod 644 "$tmp/creds"
bad_key "mqtt_credentials_file = $tmp/creds" "mqtt_credentials_file: $tmp/creds: permissions 0644 are too open"
grep -q "run: chmod 600 $tmp/creds" "$tmp/err" && ok || bad "no fix named: $(cat "$tmp/err")"
chmod 600 "$tmp/creds"
{ cat "$tmp/rig.conf"; echo "mqtt_credentials_file = $tmp/creds"; } >"$tmp/good.conf"
expect 0 "" "$D" --config "$tmp/good.conf" --db "$tmp/x.db" --check-config
printf 'no colon here\n' >"$tmp/creds"
expect 2 "mqtt_credentials_file: $tmp/creds: no ':' in the credentials line" \
    "$D" --config "$tmp/good.conf" --db "$tmp/x.db" --check-config
[ ! -e "$tmp/x.db" ] && ok || bad "a refused start created the database"

stop "$mpid" # its log is written out as it ends
grep -q 'Client torsiond-test disconnected' "$tmp/mosquitto.log" && ok || bad "the broker saw no DISCONNECT from torsiond: $(grep torsiond-test "$tmp/mosquitto.log")"
finish
