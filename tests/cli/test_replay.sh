#!/bin/sh
# torsion replay against peers started here on free loopback ports: an HTTP
# server that records POSTs and answers planned statuses, a UDP receiver and
# (when the mosquitto binary is installed) a real broker with a subscriber
# (tests/cli/replay_peer.py). What arrived is parsed and compared with the CSV
# (tests/cli/replay_check.py): every row exactly once, at its shifted time,
# with its values. Then 503 retries, a 4xx refusal, pacing, the pause, loops,
# limits, and bad usage.
set -u
. "$(dirname "$0")/lib.sh"
here=$(dirname "$0")
# the interpreter itself, not a version manager's shim (which costs 0.3 s a start here)
PY=$(python3 -c 'import sys; print(sys.executable)')
PEER="$PY $here/replay_peer.py"
CHECK="$PY $here/replay_check.py"
pids=""
trap 'for p in $pids; do kill "$p" 2>/dev/null; done; rm -rf "$tmp"' EXIT

# a run of 0.5 s at 1 kHz: 501 rows of 12 columns (10 of them torsiond's channels)
"$T" simulate --duration 0.5 --out "$tmp/run.csv" 2>/dev/null || { bad "torsion simulate"; finish; exit 1; }
rows=$(($(wc -l <"$tmp/run.csv") - 1))
[ "$rows" = 501 ] && ok || bad "simulate wrote $rows rows, want 501"
printf 'viewer %s ro\nrig %s rw\nops %s rw\n' ro-token-0123456789 rig-token-0123456789 ops-token-0123456789 >"$tmp/tokens"
chmod 600 "$tmp/tokens"

# waits (at most 10 s) for a file to be non-empty
wait_file() {
    for _ in $(seq 200); do [ -s "$1" ] && return 0; sleep 0.05; done
    bad "no $1 after 10 s"; return 1
}
# peer MODE NAME [args]: starts replay_peer.py MODE logging to $tmp/NAME.log; sets $pport, $ppid
peer() {
    mode=$1 name=$2; shift 2
    rm -f "$tmp/$name.log" "$tmp/$name.port"; : >"$tmp/$name.log"
    $PEER "$mode" --port-file "$tmp/$name.port" --log "$tmp/$name.log" "$@" &
    ppid=$!; pids="$pids $ppid"
    wait_file "$tmp/$name.port" && pport=$(cat "$tmp/$name.port")
}
stop() { kill "$1" 2>/dev/null; wait "$1" 2>/dev/null; }
# jq-like checks on the --json report in $tmp/out
report() { $PY -c "import json; d=json.load(open('$tmp/out')); assert $1, d" 2>"$tmp/perr" && ok || bad "report: $1: $(tail -1 "$tmp/perr")"; }
check() { $CHECK --csv "$tmp/run.csv" --report "$tmp/out" "$@" >"$tmp/chk" 2>&1 && ok || bad "replay_check $*: $(cat "$tmp/chk")"; }
R="timeout 60 $T replay"
free_port() { $PY -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }

# --- HTTP: each format arrives whole, once, at the shifted times ---
peer http h
url="http://127.0.0.1:$pport/api/v1/ingest"
expect 0 "acknowledged 6 batches, 5010 samples" $R "$tmp/run.csv" --to "$url" --no-pace --batch 100 --token-file "$tmp/tokens" --json
check --log "$tmp/h.log" --format lp
report "d['read']=={'rows':501,'samples':5010} and d['sent']['rows']==501 and d['sent']['samples']==5010"
report "d['acknowledged']['samples']==5010 and d['acknowledged']['server']['samples']==5010 and d['refused']['batches']==0"
report "len(d['channels'])==10 and 'drive_speed_rpm' not in d['channels'] and d['connections']==1"
# the first row at now, to the ms
report "abs(d['offset_ns']/1e9 - __import__('time').time()) < 30 and d['offset_ns'] % 1000000 == 0"
$PY -c "
import json
r=[json.loads(l) for l in open('$tmp/h.log')]
assert len(r)==6 and len({x['client_port'] for x in r})==1, 'requests %d over %d connections' % (len(r), len({x['client_port'] for x in r}))
assert all(x['path']=='/api/v1/ingest' and x['content_type'].startswith('text/plain') for x in r)
assert all(x['authorization']=='Bearer rig-token-0123456789' for x in r), r[0]['authorization']
" && ok || bad "HTTP requests: keep-alive, path, type, token"

for f in csv json json-list; do
    : >"$tmp/h.log"
    expect 0 "acknowledged" $R "$tmp/run.csv" --to "$url" --format "$f" --no-pace --batch 64 \
        --channels shaft_in_torque_Nm,housing_angle_rad,drive_speed_rpm --map housing_angle_rad=phi_R \
        --t0 1734000000.25 --token-file "$tmp/tokens" --token-name ops --json
    check --log "$tmp/h.log" --format "$f" --expect shaft_in_torque_Nm=shaft_in_torque_Nm,housing_angle_rad=phi_R,drive_speed_rpm=drive_speed_rpm
    report "d['offset_ns']==1734000000250000000 and d['acknowledged']['server']['samples']==1503"
done
grep -q '"authorization": "Bearer ops-token-0123456789"' "$tmp/h.log" && ok || bad "--token-name ops not used"
$PY -c "
import json,base64
r=[json.loads(l) for l in open('$tmp/h.log')]
assert all(x['content_type']=='application/json' for x in r)
b=base64.b64decode(r[0]['body']).decode()
assert b.startswith('[{\"t\":1734000000.25,\"drive_speed_rpm\":0.0000,\"shaft_in_torque_Nm\":0.0000,\"phi_R\":0.000000e+00},{\"t\":1734000000.251,'), b[:120]
" && ok || bad "json-list body"

# line protocol at ms precision: ?precision=ms added to the URL
: >"$tmp/h.log"
expect 0 "" $R "$tmp/run.csv" --to "$url?x=1" --precision ms --no-pace --json
check --log "$tmp/h.log" --format lp --unit-ns 1000000
grep -q '"path": "/api/v1/ingest?x=1&precision=ms"' "$tmp/h.log" && ok || bad "precision not added to the URL: $(head -c 300 "$tmp/h.log")"
# ... and taken from the URL (the InfluxDB form)
: >"$tmp/h.log"
expect 0 "" $R "$tmp/run.csv" --to "http://127.0.0.1:$pport/write?db=bench&precision=us" --no-pace --json
check --log "$tmp/h.log" --format lp --unit-ns 1000
expect 2 "--precision ms: the URL says precision=us" $R "$tmp/run.csv" --to "http://127.0.0.1:$pport/write?precision=us" --precision ms

# limits, loops and the pause, as fast as possible
: >"$tmp/h.log"
expect 0 "stopped at --duration" $R "$tmp/run.csv" --to "$url" --no-pace --duration 0.25 --json
report "d['sent']['rows']==250"
check --log "$tmp/h.log" --format lp
: >"$tmp/h.log"
expect 0 "stopped at --rows" $R "$tmp/run.csv" --to "$url" --no-pace --loop --rows 1200 --batch 250 --json
report "d['sent']['rows']==1200 and d['passes']==3 and d['loop_period_ns']==501000000"
check --log "$tmp/h.log" --format lp
: >"$tmp/h.log"
expect 0 "" $R "$tmp/run.csv" --to "$url" --no-pace --pause-at 0.2 --pause-for 1 --json
report "d['pause']=={'row':200,'shift_ns':1000000000} and d['elapsed_s']>=1.0"
check --log "$tmp/h.log" --format lp
stop "$ppid"

# --- HTTP: the server says it closes after each answer: one connection a request ---
peer http hc --close
expect 0 "acknowledged 6 batches" $R "$tmp/run.csv" --to "http://127.0.0.1:$pport/i" --no-pace --batch 100 --json
report "d['connections']==6"
check --log "$tmp/hc.log" --format lp
stop "$ppid"

# --- the server drops each kept-alive connection unannounced: reopened, sent again ---
peer http hd --drop
expect 0 "acknowledged 6 batches" $R "$tmp/run.csv" --to "http://127.0.0.1:$pport/i" --no-pace --batch 100 --json
report "d['connections']==6 and d['acknowledged']['server']['samples']==5010"
check --log "$tmp/hd.log" --format lp
stop "$ppid"

# --- a chunked answer is read through; an answer that never comes times out ---
peer http hk --chunked --plan 200x3,0
expect 1 "127.0.0.1:$pport: Connection timed out before an answer" $R "$tmp/run.csv" --to "http://127.0.0.1:$pport/i" --no-pace --batch 100 --timeout 0.5 --json
report "d['acknowledged']['batches']==3 and d['acknowledged']['server']['samples']==3000 and d['unanswered']=={'batches':1,'samples':1000} and d['connections']==1"
stop "$ppid"

# --- 503 + Retry-After, retried; then a refusal; then a server that stays busy ---
peer http h503 --plan 503x2 --retry-after 0.3
expect 0 "retried 2 (503" $R "$tmp/run.csv" --to "http://127.0.0.1:$pport/i" --no-pace --batch 100 --json
report "d['retried']==2 and abs(d['retry_wait_s']-0.6)<1e-9 and d['elapsed_s']>=0.6 and d['acknowledged']['batches']==6"
check --log "$tmp/h503.log" --format lp --status-ok
[ "$(wc -l <"$tmp/h503.log")" = 8 ] && ok || bad "503 retries: $(wc -l <"$tmp/h503.log") requests, want 8"
stop "$ppid"
peer http hbusy --plan 503x100 --retry-after 0.05
expect 1 "HTTP 503 busy: busy, retry later (after 2 retries" $R "$tmp/run.csv" --to "http://127.0.0.1:$pport/i" --no-pace --retries 2
[ "$(wc -l <"$tmp/hbusy.log")" = 3 ] && ok || bad "--retries 2: $(wc -l <"$tmp/hbusy.log") requests, want 3"
: >"$tmp/hbusy.log"
expect 1 "after 2 retries, 0.1 s waited" $R "$tmp/run.csv" --to "http://127.0.0.1:$pport/i" --no-pace --retry-max 0.1
stop "$ppid"

peer http h400 --plan 200,400 --message "line 3: field x: refused on purpose"
expect 1 "first refusal: HTTP 400 bad_request: line 3: field x: refused on purpose" $R "$tmp/run.csv" --to "http://127.0.0.1:$pport/i" --no-pace --batch 100 --json
[ "$(wc -l <"$tmp/h400.log")" = 2 ] && ok || bad "a 4xx did not stop the replay: $(wc -l <"$tmp/h400.log") requests"
report "d['refused']['batches']==1 and d['refused']['samples']==1000 and d['refused']['first_status']==400 and d['acknowledged']['batches']==1 and d['stopped']=='error'"
stop "$ppid"
peer http h400 --plan 200,400 --message "line 3: field x: refused on purpose"
expect 1 "refused 1 batches, 1000 samples" $R "$tmp/run.csv" --to "http://127.0.0.1:$pport/i" --no-pace --batch 100 --keep-going
[ "$(wc -l <"$tmp/h400.log")" = 6 ] && ok || bad "--keep-going: $(wc -l <"$tmp/h400.log") requests, want 6"
stop "$ppid"

# nobody listening
dead=$(free_port)
expect 1 "connect to 127.0.0.1:$dead: Connection refused" $R "$tmp/run.csv" --to "http://127.0.0.1:$dead/i"

# --- pacing: --speed 1 takes about the data's duration (a loose lower bound) ---
"$T" simulate --duration 1 --out "$tmp/run1.csv" 2>/dev/null
peer http hp
expect 0 "" $R "$tmp/run1.csv" --to "http://127.0.0.1:$pport/i" --speed 1 --json
report "d['elapsed_s']>=0.8 and d['sent']['batches']==11"
expect 0 "" $R "$tmp/run1.csv" --to "http://127.0.0.1:$pport/i" --speed 4 --json
report "0.2<=d['elapsed_s']"
# an interrupted --loop stops at the signal with its report, everything acknowledged
"$T" replay "$tmp/run1.csv" --to "http://127.0.0.1:$pport/i" --loop --json >"$tmp/out" 2>"$tmp/err" &
rp=$!
sleep 1.2
kill -INT "$rp"
for _ in $(seq 100); do kill -0 "$rp" 2>/dev/null || break; sleep 0.05; done
kill -9 "$rp" 2>/dev/null # still there after 5 s: the wait below reports 137
wait "$rp"; st=$?
[ "$st" = 0 ] && grep -q "stopped at signal" "$tmp/err" && ok || bad "SIGINT: exit $st, $(tail -2 "$tmp/err")"
report "d['stopped']=='signal' and d['sent']['rows']>=900 and d['acknowledged']['samples']==d['sent']['samples']"
stop "$ppid"

# --- UDP: one row a datagram, or 7 ---
peer udp u
expect 0 "sent 501 rows, 5010 samples in 501 datagrams" $R "$tmp/run.csv" --udp "127.0.0.1:$pport" --no-pace --json
sleep 0.3
check --log "$tmp/u.log" --format lp
: >"$tmp/u.log"
expect 0 "in 72 datagrams" $R "$tmp/run.csv" --udp "127.0.0.1:$pport" --speed 5 --per-datagram 7 --json
sleep 0.3
check --log "$tmp/u.log" --format lp
[ "$(wc -l <"$tmp/u.log")" = 72 ] && ok || bad "--per-datagram 7: $(wc -l <"$tmp/u.log") datagrams arrived, want 72"
stop "$ppid"

# --- MQTT: a real broker, QoS 1 ---
if command -v mosquitto >/dev/null 2>&1; then
    started=""
    for _ in 1 2 3; do
        mport=$(free_port)
        printf 'listener %s 127.0.0.1\nallow_anonymous true\npersistence false\n' "$mport" >"$tmp/mosquitto.conf"
        mosquitto -c "$tmp/mosquitto.conf" >"$tmp/mosquitto.log" 2>&1 &
        mpid=$!; pids="$pids $mpid"
        for _ in $(seq 100); do grep -q "running" "$tmp/mosquitto.log" && break; kill -0 "$mpid" 2>/dev/null || break; sleep 0.05; done
        grep -q running "$tmp/mosquitto.log" && { started=1; break; }
        stop "$mpid"
    done
    if [ -n "$started" ]; then
        for f in lp json; do
            rm -f "$tmp/m.ready"; : >"$tmp/m.log"
            $PEER mqtt --port "$mport" --topic rig/torsion --ready "$tmp/m.ready" --log "$tmp/m.log" &
            spid=$!; pids="$pids $spid"
            wait_file "$tmp/m.ready"
            expect 0 "acknowledged 11 messages, 5010 samples (PUBACK)" $R "$tmp/run.csv" --mqtt "127.0.0.1:$mport" --topic rig/torsion --format "$f" --no-pace --batch 50 --json
            for _ in $(seq 100); do [ "$(wc -l <"$tmp/m.log")" -ge 11 ] && break; sleep 0.05; done
            check --log "$tmp/m.log" --format "$f"
            stop "$spid"
        done
        expect 0 "" $R "$tmp/run.csv" --mqtt "127.0.0.1:$mport" --topic rig/torsion --speed 10 --json
        report "d['acknowledged']['messages']==d['sent']['batches']==6 and d['elapsed_s']>=0.04"
        stop "$mpid"
        expect 1 "mqtt 127.0.0.1:$mport: Connection refused" $R "$tmp/run.csv" --mqtt "127.0.0.1:$mport" --topic t
    else
        bad "mosquitto did not start: $(tail -3 "$tmp/mosquitto.log")"
    fi
else
    echo "test_replay: skipping the MQTT cases: no mosquitto binary (scripts/deps.sh check installs it)"
fi

# --- the real torsiond in rig mode: every format parsed, committed and counted ---
D=${TORSIOND:-build/torsiond}
if [ -x "$D" ] && "$D" --source rig --check-config --db "$tmp/probe.db" >/dev/null 2>&1; then
    printf 'viewer %s ro\ndaq %s ingest\n' ro-token-0123456789 daq-token-0123456789 >"$tmp/rig-tokens"
    chmod 600 "$tmp/rig-tokens"
    "$D" --source rig --port 0 --db "$tmp/rig.db" --token-file "$tmp/rig-tokens" 2>"$tmp/rig.log" &
    dpid=$!; pids="$pids $dpid"
    if wait_ready "$tmp/rig.log"; then
        n=0
        for f in lp csv json json-list; do
            expect 0 "accepted 5010, stored 5010" $R "$tmp/run.csv" --to "$base/api/v1/ingest" --format "$f" --no-pace \
                --batch 100 --token-file "$tmp/rig-tokens" --t0 $(($(date +%s) - 3600 + n)) --json
            report "d['acknowledged']['server']['stored']==5010 and d['refused']['batches']==0"
            n=$((n + 1))
        done
        curl -s "$base/api/v1/status" >"$tmp/out"
        report "d['rig']['ingest']['stored']==4*5010 and d['rig']['ingest']['batches']==4*6"
        # a refusal reports torsiond's message (a value beyond the store's float32 range)
        printf 't,motor_speed_rpm\n0,1\n0.001,1e300\n' >"$tmp/huge.csv"
        expect 1 "first refusal: HTTP 400 bad_request: line 2: field motor_speed_rpm" $R "$tmp/huge.csv" \
            --to "$base/api/v1/ingest" --no-pace --token-file "$tmp/rig-tokens"
    else
        bad "torsiond --source rig did not become ready: $not_ready"
    fi
    stop "$dpid"
else
    echo "test_replay: skipping the torsiond cases: $D is missing or has no rig mode"
fi

# --- bad usage: exit 2 naming the option ---
csv="$tmp/run.csv"
expect 2 "no destination" $R "$csv"
expect 2 "more than one destination" $R "$csv" --to http://127.0.0.1:1/ --udp 127.0.0.1:1
expect 2 "no FILE.csv given" $R --to http://127.0.0.1:1/
expect 2 "--to: only http:// URLs" $R "$csv" --to https://127.0.0.1/x
expect 2 "--to: bad port" $R "$csv" --to http://127.0.0.1:99999/x
expect 2 "--udp: expected HOST:PORT" $R "$csv" --udp 127.0.0.1
expect 2 "--topic: --mqtt needs a topic" $R "$csv" --mqtt 127.0.0.1:1883
expect 2 "--topic: --mqtt needs a topic to publish on (no wildcards" $R "$csv" --mqtt 127.0.0.1:1883 --topic 'a/#'
expect 2 "--format: expected lp, csv, json or json-list, got 'xml'" $R "$csv" --to http://127.0.0.1:1/ --format xml
expect 2 "--format: UDP carries line protocol only" $R "$csv" --udp 127.0.0.1:1 --format csv
expect 2 "--precision: only for --format lp" $R "$csv" --to http://127.0.0.1:1/ --format csv --precision ms
expect 2 "--precision: " $R "$csv" --to http://127.0.0.1:1/ --precision h
expect 2 "--speed: must be in [0, 1e+06], got -1" $R "$csv" --to http://127.0.0.1:1/ --speed -1
expect 2 "--speed: expected a number" $R "$csv" --to http://127.0.0.1:1/ --speed fast
expect 2 "--no-pace and --speed 2 contradict" $R "$csv" --to http://127.0.0.1:1/ --speed 2 --no-pace
expect 2 "--batch: expected a whole number in [1, 10000000], got '0'" $R "$csv" --to http://127.0.0.1:1/ --batch 0
expect 2 "--batch: expected a whole number" $R "$csv" --to http://127.0.0.1:1/ --batch 1.5
expect 2 "--per-datagram: only with --udp" $R "$csv" --to http://127.0.0.1:1/ --per-datagram 3
expect 2 "--pause-at: needs --pause-for S" $R "$csv" --to http://127.0.0.1:1/ --pause-at 1
expect 2 "--pause-for: needs --pause-at T" $R "$csv" --to http://127.0.0.1:1/ --pause-for 1
expect 2 "--t0: expected Unix s" $R "$csv" --to http://127.0.0.1:1/ --t0 yesterday
expect 2 "--rows: expected a whole number" $R "$csv" --to http://127.0.0.1:1/ --rows -5
expect 2 "--retries: only with --to URL" $R "$csv" --udp 127.0.0.1:1 --retries 3
expect 2 "--token-name: needs --token-file" $R "$csv" --to http://127.0.0.1:1/ --token-name ops
expect 2 "--channels: no column 'torque' in" $R "$csv" --to http://127.0.0.1:1/ --channels shaft_in_torque_Nm,torque
expect 2 "--channels: the time column cannot be sent" $R "$csv" --to http://127.0.0.1:1/ --channels t
expect 2 "--channels: 'tool_speed_rpm' given twice" $R "$csv" --to http://127.0.0.1:1/ --channels tool_speed_rpm,tool_speed_rpm
expect 2 "--map: 'drive_speed_rpm' is not a column being sent" $R "$csv" --to http://127.0.0.1:1/ --map drive_speed_rpm=x
expect 2 "--map: expected ours=rig" $R "$csv" --to http://127.0.0.1:1/ --map shaft_in_torque_Nm
expect 2 "--map: two columns would be sent as 'tool_speed_rpm'" $R "$csv" --to http://127.0.0.1:1/ --map motor_speed_rpm=tool_speed_rpm
expect 2 "unknown option '--sped'" $R "$csv" --to http://127.0.0.1:1/ --sped 2
expect 2 "--token-file: $tmp/none: No such file" $R "$csv" --to http://127.0.0.1:1/ --token-file "$tmp/none"
printf 'viewer %s ro\n' ro-token-0123456789 >"$tmp/ro-tokens"
expect 2 "no rw or ingest token" $R "$csv" --to http://127.0.0.1:1/ --token-file "$tmp/ro-tokens"
expect 2 "--token-name: no token named 'nobody'" $R "$csv" --to http://127.0.0.1:1/ --token-file "$tmp/tokens" --token-name nobody
expect 0 "" $R --help
grep -q "usage: torsion replay FILE.csv" "$tmp/out" && ok || bad "--help: $(head -3 "$tmp/out")"

# --- a missing file or an unreadable CSV: exit 2 naming the file and line ---
expect 2 "$tmp/missing.csv: No such file or directory" $R "$tmp/missing.csv" --to http://127.0.0.1:1/
: >"$tmp/empty.csv"
expect 2 "empty.csv: empty (expected a header" $R "$tmp/empty.csv" --to http://127.0.0.1:1/
printf 't,motor_speed_rpm\n' >"$tmp/h.csv"
expect 2 "h.csv: no rows after the header" $R "$tmp/h.csv" --to http://127.0.0.1:1/
printf 'time,motor_speed_rpm\n0,1\n' >"$tmp/not.csv"
expect 2 "not.csv: line 1: the header has no column t" $R "$tmp/not.csv" --to http://127.0.0.1:1/
printf 't,x,y\n0,1,2\n' >"$tmp/none.csv"
expect 2 "none.csv: no column is one of torsiond's channels" $R "$tmp/none.csv" --to http://127.0.0.1:1/
printf 't,motor_speed_rpm,tool_speed_rpm\n0,1,2\n0.001,1\n' >"$tmp/ragged.csv"
expect 2 "ragged.csv: line 3: 2 cells, the header has 3" $R "$tmp/ragged.csv" --to http://127.0.0.1:1/
printf 't,motor_speed_rpm\n0,1\n0.001,fast\n' >"$tmp/word.csv"
expect 2 "word.csv: line 3, column motor_speed_rpm: 'fast' is not a number" $R "$tmp/word.csv" --to http://127.0.0.1:1/
printf 't,motor_speed_rpm\n0,1\n0.001,NaN\n' >"$tmp/nan.csv"
expect 2 "nan.csv: line 3, column motor_speed_rpm: 'NaN' is not a finite number" $R "$tmp/nan.csv" --to http://127.0.0.1:1/
printf 't,motor_speed_rpm\n1,1\n0.5,2\n' >"$tmp/back.csv"
expect 2 "back.csv: line 3: t = 0.5 is before the previous row's" $R "$tmp/back.csv" --to http://127.0.0.1:1/
printf 't,motor_speed_rpm\nnoon,1\n' >"$tmp/t.csv"
expect 2 "t.csv: line 2: t = 'noon' is not a time in s" $R "$tmp/t.csv" --to http://127.0.0.1:1/
printf 't,motor_speed_rpm\n0,1\n0.001,2\n0.0035,3\n' >"$tmp/uneven.csv"
expect 2 "--format json: the rows are not evenly spaced (row 2, t = 0.001," $R "$tmp/uneven.csv" --to http://127.0.0.1:1/ --format json
expect 2 "$tmp: not a regular file" $R "$tmp" --to http://127.0.0.1:1/
printf 't,motor_speed_rpm\n0,1\n9000000000,2\n' >"$tmp/span.csv"
expect 2 "span.csv: the rows span more than 1e8 s" $R "$tmp/span.csv" --to http://127.0.0.1:1/
printf 't,motor_speed_rpm\n0,1\n' >"$tmp/one.csv"
expect 2 "--loop: needs at least 2 rows" $R "$tmp/one.csv" --to http://127.0.0.1:1/ --loop

# cells in other spellings are sent as JSON numbers; empty cells are no sample
peer http hs
printf 't,motor_speed_rpm,tool_speed_rpm\n0,+1.5,\n0.001,.25,7\n0.002,,\n0.003,1e3,-0\n' >"$tmp/spell.csv"
expect 0 "4 rows, 5 samples of 2 channels" $R "$tmp/spell.csv" --to "http://127.0.0.1:$pport/i" --format json --no-pace --t0 100
$PY -c "
import json,base64
r=[json.loads(l) for l in open('$tmp/hs.log')]
b=base64.b64decode(r[0]['body']).decode()
assert b=='{\"t0\":100,\"rate_hz\":1000,\"channels\":{\"motor_speed_rpm\":[1.5,0.25,null,1e3],\"tool_speed_rpm\":[null,7,null,-0]}}', b
" && ok || bad "respelt cells: $(head -c 300 "$tmp/hs.log")"
: >"$tmp/hs.log"
expect 0 "4 rows, 5 samples" $R "$tmp/spell.csv" --to "http://127.0.0.1:$pport/i" --no-pace --t0 100 --json
report "d['sent']['rows']==4 and d['sent']['samples']==5"
$PY -c "
import json,base64
r=[json.loads(l) for l in open('$tmp/hs.log')]
b=base64.b64decode(r[0]['body']).decode()
assert b=='torsion motor_speed_rpm=1.5 100000000000\ntorsion motor_speed_rpm=0.25,tool_speed_rpm=7 100001000000\ntorsion motor_speed_rpm=1e3,tool_speed_rpm=-0 100003000000\n', repr(b)
" && ok || bad "line protocol of empty cells: $(head -c 300 "$tmp/hs.log")"
stop "$ppid"

finish
