#!/bin/sh
# A simulated run replayed into the real torsiond in rig mode, and what came
# out checked against it (docs/rig.md, "Testing"):
# - UDP at the data's pace, with a pause: what is stored is exactly the CSV's
#   (to the ms, as float32) and the losses are the daemon's counters; the
#   command datagrams equal those of the controller run offline on the same
#   measurements (build/tools/ctl_offline); the watchdog trips at the pause
#   and recovers after it (datagrams, status, events);
# - HTTP in each format (lp, csv, json, json-list): every acknowledged sample
#   stored with its value, checked through GET /api/v1/raw (paged);
# - GET /api/v1/raw itself: paging, CSV, every refusal naming its parameter;
# - the bad-input matrix of the three formats: a 4xx naming the problem and
#   nothing of the request stored;
# - kill -9 during a sustained ingest: every acknowledged sample is there
#   after the restart.
# tests/cli/test_rig.sh covers the routes, tokens and refusals one by one.
set -u
. "$(dirname "$0")/lib.sh"
here=$(dirname "$0")
D=${TORSIOND:-build/torsiond}
OFF=${CTL_OFFLINE:-build/tools/ctl_offline}
PY=$(python3 -c 'import sys; print(sys.executable)')
CHK="$PY $here/rig_replay_check.py"
R="timeout 60 $T replay"
pids=""
trap 'touch "$tmp/stop"; for p in $pids; do kill "$p" 2>/dev/null; done; sleep 0.2; [ -n "${KEEP_TMP:-}" ] && echo "kept $tmp" || rm -rf "$tmp"' EXIT
printf 'ops %s rw\ndaq %s ingest\n' rw-secret-token-0123 daq-secret-token-0123 >"$tmp/tokens"
chmod 600 "$tmp/tokens"
IN="Authorization: Bearer daq-secret-token-0123"
start=$(date +%s)
at() { echo "test_rig_replay: $1 (at $(($(date +%s) - start)) s)"; }
for f in "$D" "$OFF"; do
    [ -x "$f" ] || { bad "$f is missing (make all build/tools/ctl_offline)"; finish; exit 1; }
done

req() { # req WANT METHOD PATH [curl args...]: body in $tmp/body, headers in $tmp/hdr
    want=$1 m=$2 p=$3; shift 3
    got=$(curl -s -o "$tmp/body" -D "$tmp/hdr" -w '%{http_code}' -X "$m" "$base$p" "$@")
    if [ "$got" = "$want" ]; then ok; else bad "$m $p -> $got, want $want: $(head -c 300 "$tmp/body")"; fi
}
body_has() { grep -qF -- "$1" "$tmp/body" && ok || bad "body lacks '$1': $(head -c 300 "$tmp/body")"; }
json() { $PY -c "import json,sys; d=json.load(open('$tmp/body')); $1" && ok || bad "json check failed: $1 on $(head -c 400 "$tmp/body")"; }
report() { $PY -c "import json; d=json.load(open('$1')); assert $2, d" 2>"$tmp/perr" && ok || bad "report $1: $2: $(tail -1 "$tmp/perr")"; }
check() { # check WHAT ARGS...: rig_replay_check.py, its summary in $tmp/chk
    what=$1; shift
    $CHK "$@" >"$tmp/chk" 2>"$tmp/chkerr" && ok || bad "$what: $(cat "$tmp/chkerr")"
}
# start_rig LOG: the rig daemon on $tmp/rig.db (its pid in $dpid, $base set)
start_rig() {
    "$D" --config "$tmp/rig.conf" --port 0 --db "$tmp/rig.db" --token-file "$tmp/tokens" \
        --udp-listen 127.0.0.1:0 --command-udp "127.0.0.1:$rx" 2>"$1" &
    dpid=$!
    pids="$pids $dpid"
    wait_ready "$1"
}

# ---- the run: 3 s from standstill at 1 kHz (3001 rows, 10 of torsiond's channels) ------------
"$T" simulate --duration 3 --out "$tmp/run.csv" 2>/dev/null || { bad "torsion simulate"; finish; exit 1; }
rows=$(($(wc -l <"$tmp/run.csv") - 1))
[ "$rows" = 3001 ] && ok || bad "simulate wrote $rows rows, want 3001"

# ---- the command's receiver: one line per datagram into $tmp/cmds ----------------------------
cat >"$tmp/receiver.py" <<'PY'
import os, socket, sys, time
tmp = sys.argv[1]
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
s.bind(("127.0.0.1", 0))
s.settimeout(0.1)
open(tmp + "/rx_port.tmp", "w").write(str(s.getsockname()[1]))
os.rename(tmp + "/rx_port.tmp", tmp + "/rx_port")
end = time.time() + 90
with open(tmp + "/cmds", "w") as out:
    while time.time() < end and not os.path.exists(tmp + "/stop"):
        try:
            d = s.recv(65536)
        except socket.timeout:
            continue
        out.write(d.decode() + "\n")
        out.flush()
PY
$PY "$tmp/receiver.py" "$tmp" &
pids="$pids $!"
for _ in $(seq 100); do [ -s "$tmp/rx_port" ] && break; sleep 0.05; done
rx=$(cat "$tmp/rx_port")

cat >"$tmp/rig.conf" <<EOF
source = rig
rig_max_age_s = 0.1
ingest_max_body_mb = 1
EOF
if ! start_rig "$tmp/log"; then
    bad "rig daemon did not become ready: $not_ready"
    finish
    exit 1
fi
udp=$(sed -n 's|.*udp: listening on 127.0.0.1:\([0-9]*\) .*|\1|p' "$tmp/log" | head -1)
[ -n "$udp" ] && ok || bad "no 'udp: listening on' line: $(head -5 "$tmp/log")"
req 200 GET /api/v1/setpoints
json "assert d['damping_mode'] == 'semi-active'"
sp=$($PY -c "import json; d=json.load(open('$tmp/body')); print('--mode %s --epsilon %r --c-base %r --smoothing %r --damping %r' % (d['damping_mode'], d['epsilon'], d['c_base_Nspm'], d['smoothing_s'], d['damping_Nspm']))")

# ---- UDP at the data's pace, paused 0.5 s at 1.5 s --------------------------------------------
at "UDP"
$CHK poll --base "$base" --out "$tmp/polled" --stop "$tmp/poll_stop" --limit 20 &
poller=$!
pids="$pids $poller"
expect 0 "sent 3001 rows, 30010 samples in 3001 datagrams" $R "$tmp/run.csv" --udp "127.0.0.1:$udp" \
    --pause-at 1.5 --pause-for 0.5 --json
cp "$tmp/out" "$tmp/udp.json"
report "$tmp/udp.json" "d['pause'] == {'row': 1500, 'shift_ns': 500000000}"
wait_ingest_settled 10 2>"$tmp/perr" && ok || bad "$(cat "$tmp/perr")"
sleep 0.1 # the last periods' command datagrams
touch "$tmp/poll_stop"
wait "$poller"
cp "$tmp/cmds" "$tmp/cmds_udp"
# stored: exactly what was sent, less what UDP lost, as the daemon counts it
check "UDP samples in the store" raw --base "$base" --csv "$tmp/run.csv" --report "$tmp/udp.json" --mode subset
stored=$($PY -c "import json; print(json.load(open('$tmp/chk'))['rows_stored'])")
req 200 GET /api/v1/status
json "u = d['rig']['udp']; assert u['accepted'] == $stored and u['samples'] == 10 * $stored and u['bad'] == 0 and u['dropped'] == u['datagrams'] - u['accepted'] and u['datagrams'] <= 3001, (u, $stored)"
json "assert d['rig']['ingest']['stored'] == 10 * $stored and d['rig']['ingest']['dropped_samples'] == 0, d['rig']['ingest']"
echo "test_rig_replay: UDP: $stored of 3001 rows stored ($((3001 - stored)) lost)"
[ "$stored" -ge 2900 ] && ok || bad "UDP on loopback lost $((3001 - stored)) of 3001 datagrams"

# the controller: each command datagram against the controller run offline on the same samples
offset=$($PY -c "import json; print(json.load(open('$tmp/udp.json'))['offset_ns'])")
# shellcheck disable=SC2086
"$OFF" --csv "$tmp/run.csv" --commands "$tmp/cmds_udp" --offset-ns "$offset" --pause-row 1500 \
    --pause-shift-ns 500000000 --stale 0.1 $sp >"$tmp/offline" 2>"$tmp/offerr" && ok ||
    bad "ctl_offline: $(cat "$tmp/offerr")"
check "commands against the offline controller" cmds --offline "$tmp/offline" --rel 1e-9 --edge 3 \
    --agree 20 --reconverge 600 --min-active 1000
echo "test_rig_replay: controller: $(cat "$tmp/chk")"
# the watchdog: fallback rig_max_age_s after the last sample before the pause, recovery
# recover_s (0.1 s of sample time) after they resume, in the datagrams (the slack: this
# machine's stalls; tests/cli/test_rig.sh times the fallback closer) ...
check "watchdog in the command datagrams" watchdog --report "$tmp/udp.json" --csv "$tmp/run.csv" \
    --cmds "$tmp/cmds_udp" --max-age 0.1 --recover 0.1 --slack 0.25
echo "test_rig_replay: watchdog: $(cat "$tmp/chk")"
# ... in the status polled meanwhile ...
$PY - "$tmp/polled" "$tmp/udp.json" <<'PY' && ok || bad "status during the pause: $(tail -3 "$tmp/polled")"
import json, sys
p = [tuple(float(x) for x in l.split()) for l in open(sys.argv[1]) if l.strip()]
r = json.load(open(sys.argv[2]))
t0 = r["offset_ns"] * 1e-9
pause_from, pause_to = t0 + 1.5, t0 + 2.0  # the rig's link is down
before = [fb for t, fb, st in p if t0 + 0.3 < t < pause_from - 0.05]
during = [(fb, st) for t, fb, st in p if pause_from + 0.2 < t < pause_to - 0.05]
after = [fb for t, fb, st in p if pause_to + 0.3 < t < t0 + 3.4]
# a stall of this machine over rig_max_age_s is a fallback too: most, not all, polls
assert before and sum(before) <= 0.2 * len(before), before
assert during and all(fb and st for fb, st in during), during
assert after and sum(after) <= 0.2 * len(after), after
PY
# ... and as events
req 200 GET "/api/v1/events?limit=1000"
json "k = [(e['kind'], e['message']) for e in d['events']]; assert any(x == 'alarm' and m.startswith('measurements stale: the housing sample is') for x, m in k) and any(x == 'recovered' and m == 'measurements fresh again' for x, m in k) and any(x == 'fallback' for x, m in k), k"

# ---- HTTP, each format: everything acknowledged is stored with its value ------------------------
at "HTTP formats"
n=0
t_lp=$(($(date +%s) - 7200))
for f in lp csv json json-list; do
    t0=$((t_lp + 10 * n))
    expect 0 "acknowledged" $R "$tmp/run.csv" --to "$base/api/v1/ingest" --format "$f" --no-pace --batch 1000 \
        --token-file "$tmp/tokens" --token-name daq --t0 "$t0" --json
    cp "$tmp/out" "$tmp/http_$f.json"
    report "$tmp/http_$f.json" "d['acknowledged']['samples'] == 30010 and d['acknowledged']['server']['stored'] == 30010 and d['refused']['batches'] == 0"
    # json pages of 1000 for lp (4 pages a channel), the CSV export for csv
    case $f in
        lp) check "HTTP $f" raw --base "$base" --csv "$tmp/run.csv" --report "$tmp/http_$f.json" --limit 1000 ;;
        csv) check "HTTP $f" raw --base "$base" --csv "$tmp/run.csv" --report "$tmp/http_$f.json" --format csv --limit 1200 ;;
        *) check "HTTP $f" raw --base "$base" --csv "$tmp/run.csv" --report "$tmp/http_$f.json" ;;
    esac
    n=$((n + 1))
done
$PY -c "import json; d=json.load(open('$tmp/chk')); assert d['rows_stored'] == 3001 and len(d['channels']) == 10, d" && ok ||
    bad "HTTP json-list: $(cat "$tmp/chk")"

# ---- GET /api/v1/raw: the shape, the pages, the refusals ---------------------------------------
at "raw route"
t0=$t_lp # the lp run's
req 200 GET "/api/v1/raw?channel=housing_torque_Nm&from=$t0&to=$((t0 + 1))&limit=400"
json "assert d['channel'] == 'housing_torque_Nm' and d['unit'] == 'N m' and d['from'] == $t0 and d['to'] == $t0 + 1 and d['count'] == 400 and len(d['t']) == len(d['v']) == 400"
json "assert d['t'][0] == $t0 and abs(d['t'][399] - ($t0 + 0.399)) < 1e-6 and isinstance(d['next_cursor'], str)"
cur=$($PY -c "import json; print(json.load(open('$tmp/body'))['next_cursor'])")
req 200 GET "/api/v1/raw?channel=housing_torque_Nm&from=$t0&to=$((t0 + 1))&limit=400&cursor=$cur"
json "assert abs(d['t'][0] - ($t0 + 0.4)) < 1e-6 and d['count'] == 400"
req 200 GET "/api/v1/raw?channel=housing_torque_Nm&from=$t0&to=$((t0 + 1))&limit=1000"
json "assert d['count'] == 1000 and d['next_cursor'] is None" # exactly a page: no further one
req 200 GET "/api/v1/raw?channel=housing_torque_Nm&from=$((t0 - 100))&to=$((t0 - 50))"
json "assert d['count'] == 0 and d['t'] == [] and d['next_cursor'] is None"
req 200 GET "/api/v1/raw?channel=motor_speed_rpm&from=$t0&to=$((t0 + 1))&limit=10&format=csv"
grep -qi '^Content-Disposition: attachment; filename="torsiond-raw-motor_speed_rpm-'"$t0-$((t0 + 1))"'.csv"' "$tmp/hdr" && ok ||
    bad "raw CSV: no Content-Disposition: $(cat "$tmp/hdr")"
grep -qi '^X-Next-Cursor: r1' "$tmp/hdr" && ok || bad "raw CSV: no X-Next-Cursor: $(cat "$tmp/hdr")"
grep -qi '^Content-Type: text/csv' "$tmp/hdr" && ok || bad "raw CSV: $(grep -i content-type "$tmp/hdr")"
[ "$(head -1 "$tmp/body")" = "t,motor_speed_rpm" ] && [ "$(wc -l <"$tmp/body")" = 11 ] && ok ||
    bad "raw CSV body: $(head -3 "$tmp/body")"
rq() { req 400 GET "/api/v1/raw?$1"; body_has "$2"; }
rq "channel=nope&from=$t0&to=$((t0 + 1))" 'channel: unknown \"nope\"'
rq "from=$t0&to=$((t0 + 1))" "channel: required"
rq "channel=a%20b&from=$t0&to=$((t0 + 1))" "channel: 'a b' is not a channel name"
rq "channel=motor_speed_rpm&from=$((t0 + 1))&to=$t0" "to: must be greater than from"
rq "channel=motor_speed_rpm&from=-5&to=$t0" "from: must be in [0, 7258118400] (Unix seconds, 1970 to 2200), got -5"
rq "channel=motor_speed_rpm&from=$t0&to=1e12" "to: must be in [0, 7258118400]"
rq "channel=motor_speed_rpm&from=$t0&to=$((t0 + 1))&limit=0" "limit: must be an integer in [1, 100000]"
rq "channel=motor_speed_rpm&from=$t0&to=$((t0 + 1))&limit=100001" "limit: must be an integer in [1, 100000]"
rq "channel=motor_speed_rpm&from=$t0&to=$((t0 + 1))&cursor=abc" "cursor: not a cursor of this route"
rq "channel=motor_speed_rpm&from=$((t0 + 5))&to=$((t0 + 6))&cursor=$cur" "cursor: points outside [from, to)"
rq "channel=motor_speed_rpm&from=$t0&to=$((t0 + 1))&format=xml" "format: must be json or csv"
rq "channel=motor_speed_rpm&from=$t0&to=$((t0 + 1))&colour=red" "colour: unknown parameter"
rq "channel=motor_speed_rpm&channel=x&from=$t0&to=$((t0 + 1))" "channel: given more than once"
req 405 POST "/api/v1/raw?channel=motor_speed_rpm&from=$t0&to=$((t0 + 1))"

# ---- the bad-input matrix: a 4xx naming the problem, nothing of the request stored ---------------
at "bad input"
# every request carries good samples first, in a window of its own (tb..tb+60 s), each at
# its own ms; afterwards the window must be empty
tb=$(($(date +%s) - 5000))
k=0
bad_in() { # bad_in STATUS TYPE MESSAGE BODY (%T in BODY: a fresh time in s, %N: in ns)
    st=$1 ct=$2 msg=$3 b=$4
    ms=$((tb * 1000 + 5 * k))
    ts="$((ms / 1000)).$(printf %03d $((ms % 1000)))" tn="${ms}000000"
    k=$((k + 1))
    printf "%s" "$b" | LC_ALL=C sed "s/%T/$ts/g; s/%N/$tn/g" >"$tmp/req"
    req "$st" POST /api/v1/ingest -H "$IN" -H "Content-Type: $ct" --data-binary "@$tmp/req"
    body_has "$msg"
}
L=text/plain C=text/csv J=application/json
G="torsion housing_torque_Nm=5,motor_speed_rpm=6 %N"  # a good line before the bad one
# truncated
bad_in 400 $L "line 2: field housing_tor has no value (expected key=value)" "$G
torsion housing_tor"
bad_in 400 $L "line 2: " "$G
torsion housing_torque_Nm=1 17000"
bad_in 400 $C "line 3: 1 cells, the header has 3" "t,housing_torque_Nm,motor_speed_rpm
%T,5,6
%T"
bad_in 400 $J "[1].t: byte " '[{"t": %T, "housing_torque_Nm": 5, "motor_speed_rpm": 6}, {"t": '
bad_in 400 $J ".channels.housing_torque_Nm: byte 79: unterminated array" '{"t0": %T, "rate_hz": 1000, "channels": {"housing_torque_Nm": [5, 6'
# wrong types
bad_in 400 $L 'line 2: field housing_torque_Nm: the string \"x\" is not a number' "$G
torsion housing_torque_Nm=\"x\" %N"
bad_in 400 $L "line 2: field motor_speed_rpm: the boolean true is not a number" "$G
torsion motor_speed_rpm=true %N"
bad_in 400 $C "line 3: column 2 (housing_torque_Nm): 'abc' is not a number" "t,housing_torque_Nm,motor_speed_rpm
%T,5,6
%T,abc,6"
bad_in 400 $J "[1].housing_torque_Nm: a boolean is not a number" '[{"t": %T, "housing_torque_Nm": 5}, {"t": %T, "housing_torque_Nm": true}]'
bad_in 400 $J ".channels.housing_torque_Nm[1]: a string is not a number" '{"t0": %T, "rate_hz": 1000, "channels": {"housing_torque_Nm": [5, "x"]}}'
bad_in 400 $J "[1].t: " '[{"t": %T, "housing_torque_Nm": 5}, {"t": "noon", "housing_torque_Nm": 1}]'
# far in the future
bad_in 400 $L "line 2: timestamp 4000000000000000000 ns is 2.2e+09 s in the future (at most 60 s)" "$G
torsion housing_torque_Nm=1 4000000000000000000"
bad_in 400 $C "line 3: t = 4000000000 is 2.2e+09 s in the future (at most 60 s)" "t,housing_torque_Nm,motor_speed_rpm
%T,5,6
4000000000,5,6"
bad_in 400 $J "[1].t: 4000000000 is 2.2e+09 s in the future (at most 60 s)" '[{"t": %T, "housing_torque_Nm": 5}, {"t": 4000000000, "housing_torque_Nm": 1}]'
# NaN
bad_in 400 $L "line 2: field housing_torque_Nm: NaN is not a finite number" "$G
torsion housing_torque_Nm=NaN %N"
bad_in 400 $C "line 3: column 3 (motor_speed_rpm): NaN is not a finite number" "t,housing_torque_Nm,motor_speed_rpm
%T,5,6
%T,5,NaN"
bad_in 400 $J "[1].housing_torque_Nm: byte " '[{"t": %T, "housing_torque_Nm": 5}, {"t": %T, "housing_torque_Nm": NaN}]'
# duplicate keys
bad_in 400 $L "line 2: field housing_torque_Nm given twice" "$G
torsion housing_torque_Nm=1,housing_torque_Nm=2 %N"
bad_in 400 $C "line 1: column 3 (housing_torque_Nm) repeats column 2" "t,housing_torque_Nm,housing_torque_Nm
%T,5,6"
bad_in 400 $J "[1].housing_torque_Nm: given twice" '[{"t": %T, "housing_torque_Nm": 5}, {"t": %T, "housing_torque_Nm": 1, "housing_torque_Nm": 2}]'
bad_in 400 $J ".channels.housing_torque_Nm: given twice" '{"t0": %T, "rate_hz": 1000, "channels": {"housing_torque_Nm": [5], "housing_torque_Nm": [6]}}'
# invalid UTF-8 (a 0xFF byte in a key)
X=$(printf '\377')
bad_in 400 $L "line 2: invalid UTF-8 at byte" "$G
torsion housing_torque_Nm=1,$X=2 %N"
bad_in 400 $C "line 1: invalid UTF-8 at byte" "t,housing_torque_Nm,$X
%T,5,6"
bad_in 400 $J "invalid UTF-8 inside a string (byte 0xFF)" "[{\"t\": %T, \"housing_torque_Nm\": 5}, {\"t\": %T, \"$X\": 2}]"
# over the size limit (1 MiB here): 413, whatever the format
$PY -c "print('torsion housing_torque_Nm=5 %d\n' % (($tb * 1000 + 900) * 1000000) * 40000, end='')" >"$tmp/big"
req 413 POST /api/v1/ingest -H "$IN" -H "Content-Type: $L" --data-binary "@$tmp/big"
body_has "body larger than 1048576 bytes"
$PY -c "print('t,housing_torque_Nm\n' + '%.3f,5\n' % ($tb + 0.9) * 80000, end='')" >"$tmp/big"
req 413 POST /api/v1/ingest -H "$IN" -H "Content-Type: $C" --data-binary "@$tmp/big"
body_has "body larger than 1048576 bytes"
$PY -c "print('[' + ','.join(['{\"t\": %.3f, \"housing_torque_Nm\": 5}' % ($tb + 0.9)] * 40000) + ']', end='')" >"$tmp/big"
req 413 POST /api/v1/ingest -H "$IN" -H "Content-Type: $J" --data-binary "@$tmp/big"
body_has "body larger than 1048576 bytes"
sleep 0.3 # anything wrongly taken would be committed by now
check "nothing of a refused request stored" empty --base "$base" --channels housing_torque_Nm,motor_speed_rpm --from "$tb" --to "$((tb + 60))"
# unknown channels are not a refusal (docs/rig.md): the known samples of the batch are stored,
# the unknown ones reported by name and not stored
req 200 POST /api/v1/ingest -H "$IN" -H "Content-Type: $L" --data-binary "torsion housing_torque_Nm=7,oil_temp_C=40 $(((tb + 100) * 1000000000))"
json "assert d['stored'] == 1 and d['unknown'] == 1 and d['unknown_names'] == ['oil_temp_C'], d"
req 200 POST /api/v1/ingest -H "$IN" -H "Content-Type: $C" --data-binary "$(printf 't,housing_torque_Nm,oil_temp_C\n%s.001,7,40\n' $((tb + 100)))"
json "assert d['stored'] == 1 and d['unknown'] == 1 and d['unknown_names'] == ['oil_temp_C'], d"
req 200 POST /api/v1/ingest -H "$IN" -H "Content-Type: $J" --data-binary "[{\"t\": $((tb + 100)).002, \"housing_torque_Nm\": 7, \"oil_temp_C\": 40}]"
json "assert d['stored'] == 1 and d['unknown'] == 1 and d['unknown_names'] == ['oil_temp_C'], d"
req 200 GET "/api/v1/raw?channel=housing_torque_Nm&from=$((tb + 100))&to=$((tb + 101))"
json "assert d['v'] == [7, 7, 7] and [round(t * 1000) for t in d['t']] == [($tb + 100) * 1000 + i for i in range(3)], d"
req 400 GET "/api/v1/raw?channel=oil_temp_C&from=$((tb + 100))&to=$((tb + 101))"
body_has 'channel: unknown \"oil_temp_C\"'

# ---- kill -9 during a sustained ingest: every acknowledged sample survives -----------------------
at "kill -9"
tk=$(($(date +%s) - 4000))
$R "$tmp/run.csv" --to "$base/api/v1/ingest" --no-pace --loop --batch 500 --token-file "$tmp/tokens" \
    --token-name daq --t0 "$tk" --retries 0 --json >"$tmp/kill.json" 2>"$tmp/kill.err" &
rp=$!
pids="$pids $rp"
sleep 0.8
kill -9 "$dpid"
wait "$dpid" 2>/dev/null
for _ in $(seq 100); do kill -0 "$rp" 2>/dev/null || break; sleep 0.05; done
wait "$rp"
report "$tmp/kill.json" "d['acknowledged']['samples'] > 50000 and d['acknowledged']['samples'] % 10 == 0 and d['sent']['rows'] > d['acknowledged']['samples'] // 10 - 1"
acked=$($PY -c "import json; print(json.load(open('$tmp/kill.json'))['acknowledged']['samples'] // 10)")
if start_rig "$tmp/log2"; then
    check "acknowledged samples after kill -9" raw --base "$base" --csv "$tmp/run.csv" --report "$tmp/kill.json" --mode acked --acked "$acked"
    echo "test_rig_replay: kill -9: $acked rows acknowledged, $($PY -c "import json; print(json.load(open('$tmp/chk'))['rows_stored'])") stored"
    kill "$dpid"
    wait "$dpid" 2>/dev/null
    grep -q "stopped cleanly" "$tmp/log2" && ok || bad "rig daemon did not stop cleanly: $(tail -3 "$tmp/log2")"
else
    bad "the rig daemon did not restart after kill -9: $not_ready"
fi

at "done"
finish
