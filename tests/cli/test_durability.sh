#!/bin/sh
# Acknowledged means durable, one writer per database, and the faults of the
# machine, against the real daemon: N setpoint PUTs then kill -9 leave
# exactly N audit rows and the setpoints survive with their ETag; a second
# daemon on the same file is refused; the stamps follow the wall clock at
# speed 1 and a file ahead of it (or of the other time base) is refused; a
# file locked by another process, a full disk (tmpfs, when it can be
# mounted) and damaged files are named, counted and recovered from.
set -u
. "$(dirname "$0")/lib.sh"
D=${TORSIOND:-build/torsiond}
db="$tmp/t.db"
printf 'ops %s rw\n' "rw-secret-token-0123" >"$tmp/tokens"
chmod 600 "$tmp/tokens"
RW="Authorization: Bearer rw-secret-token-0123"
pid="" mnt=""
cleanup() {
    [ -n "$pid" ] && kill -9 "$pid" 2>/dev/null
    [ -n "$mnt" ] && umount "$mnt" 2>/dev/null
    rm -rf "$tmp"
}
trap cleanup EXIT

start() { # start DB [extra flags...]: sets $pid and $base; the log in $tmp/log
    sdb=$1; shift
    "$D" --port 0 --db "$sdb" --token-file "$tmp/tokens" "$@" 2>"$tmp/log" &
    pid=$!
    wait_ready "$tmp/log" && return 0
    bad "daemon did not become ready: $not_ready"
    return 1
}
stop() { kill -TERM "$pid"; wait "$pid"; pid=""; }
crash() { kill -9 "$pid"; wait "$pid" 2>/dev/null; pid=""; }
req() { # req EXPECTED_STATUS METHOD PATH [curl args...]: body in $tmp/body, headers in $tmp/hdr
    want=$1 m=$2 p=$3; shift 3
    got=$(curl -s -m 10 -o "$tmp/body" -D "$tmp/hdr" -w '%{http_code}' -X "$m" "$base$p" "$@")
    if [ "$got" = "$want" ]; then ok; else bad "$m $p -> $got, want $want: $(head -c 300 "$tmp/body")"; fi
}
json() { python3 -c "import json,sys; d=json.load(open('$tmp/body')); $1" && ok || bad "json check failed: $1 on $(head -c 400 "$tmp/body")"; }
etag() { sed -n 's/^[Ee][Tt]ag: *\(.*\)\r$/\1/p' "$tmp/hdr"; }
status() { curl -s -m 5 -o "$tmp/body" "$base/api/v1/status"; }
ready_code() { curl -s -m 5 -o /dev/null -w '%{http_code}' "$base/readyz"; }
# until COND (a shell command) holds, at most N tries 0.1 s apart
until_ok() { n=$1; shift; for _ in $(seq "$n"); do eval "$1" && return 0; sleep 0.1; done; return 1; }
sq() { sqlite3 -cmd '.timeout 2000' "$@"; }

# ---- acknowledged means durable: 30 PUTs then kill -9 -----------------------------------------
start "$db" || { finish; exit 1; }
req 200 GET /api/v1/setpoints
tag=$(etag)
echo "$tag" | grep -q '^"sp-[0-9a-f]\{8\}-1"$' && ok || bad "ETag of a new file: $tag"
n=30 i=0 fails=0 prev=""
while [ $i -lt $n ]; do
    i=$((i + 1))
    code=$(curl -s -m 10 -o /dev/null -D "$tmp/hdr" -w '%{http_code}' -X PUT -H "$RW" -H "If-Match: $tag" \
        "$base/api/v1/setpoints" -d "{\"epsilon\": $((10 + i)).5}")
    [ "$code" = 200 ] || fails=$((fails + 1))
    prev=$tag tag=$(etag)
done
crash
[ "$fails" -eq 0 ] && ok || bad "$fails of $n PUTs did not answer 200"
rows=$(sq "$db" "SELECT count(*) FROM audit WHERE field = 'epsilon'")
[ "$rows" -eq "$n" ] && ok || bad "$n PUTs answered 200 before kill -9, $rows audit rows after"

# the setpoints and their ETag survive the restart; an ETag from before the last change does not
start "$db" --damping constant || { finish; exit 1; }
req 200 GET /api/v1/setpoints
json "assert d['epsilon']==40.5 and d['damping_mode']=='semi-active', d"
[ "$(etag)" = "$tag" ] && ok || bad "ETag after the restart $(etag), before $tag"
req 412 PUT /api/v1/setpoints -H "$RW" -H "If-Match: $prev" -d '{"epsilon": 2}'
req 200 PUT /api/v1/setpoints -H "$RW" -H "If-Match: $tag" -d '{"epsilon": 2}'
tag=$(etag)
req 200 GET /api/v1/status
json "assert d['crashed_last_run'] is True and d['storage']['state']=='ok' and d['storage']['time_base']=='wall', d['storage']"

# concurrent PUTs: exactly one audit row per 200, also with kill -9 right after
before=$(sq "$db" "SELECT count(*) FROM audit")
pids=""
for i in $(seq 20); do
    curl -s -m 10 -o /dev/null -w '%{http_code}\n' -X PUT -H "$RW" "$base/api/v1/setpoints" \
        -d "{\"epsilon\": $((50 + i)).25}" >"$tmp/par.$i" &
    pids="$pids $!"
done
for j in $pids; do wait "$j"; done
crash
oks=$(cat "$tmp"/par.* | grep -c '^200$')
after=$(sq "$db" "SELECT count(*) FROM audit")
[ "$oks" -ge 1 ] && [ $((after - before)) -eq "$oks" ] && ok || bad "$oks concurrent PUTs answered 200, $((after - before)) audit rows"

# a stored value this plant refuses: the configuration's set, said and audited, a new version
cp "$db" "$tmp/limits.db"
sq "$tmp/limits.db" "UPDATE meta SET value = replace(value, '\"damping_Nspm\":1125', '\"damping_Nspm\":99999') WHERE key = 'setpoints'"
v0=$(sq "$tmp/limits.db" "SELECT value FROM meta WHERE key = 'setpoints_version'")
start "$tmp/limits.db" || { finish; exit 1; }
grep -q "stored setpoints do not fit this plant (setpoints.damping_Nspm: must be in \[0, 5000\], got 99999)" "$tmp/log" && ok ||
    bad "no warning for a stored value out of range: $(head -3 "$tmp/log")"
req 200 GET /api/v1/setpoints
json "assert d['damping_Nspm']==1125 and d['epsilon']==3.947, d"
[ "$(sq "$tmp/limits.db" "SELECT count(*) FROM audit WHERE client = 'torsiond' AND field = 'damping_Nspm' AND old = '99999'")" -eq 1 ] &&
    [ "$(sq "$tmp/limits.db" "SELECT value FROM meta WHERE key = 'setpoints_version'")" -eq $((v0 + 1)) ] && ok ||
    bad "the start's change was not recorded"
stop

# ---- one writer per database ---------------------------------------------------------------------
start "$db" || { finish; exit 1; }
opened=$(sq "$db" "SELECT value FROM meta WHERE key = 'opened_at'")
"$D" --port 0 --db "$db" --token-file "$tmp/tokens" >/dev/null 2>"$tmp/second"; st=$?
[ "$st" -eq 1 ] && ok || bad "second daemon on the same file: exit $st"
[ "$(wc -l <"$tmp/second")" -eq 1 ] && grep -q "in use by another process (pid $pid holds $db.lock)" "$tmp/second" && ok ||
    bad "second daemon's message: $(cat "$tmp/second")"
[ "$(sq "$db" "SELECT value FROM meta WHERE key = 'opened_at'")" = "$opened" ] && ok || bad "the refused daemon wrote to the file"
[ "$(ready_code)" = 200 ] && ok || bad "the first daemon is not ready after the refused one"
sq -readonly "$db" "SELECT count(*) FROM raw" >/dev/null && ok || bad "the sqlite3 shell cannot read beside the daemon"

# ---- the clock -----------------------------------------------------------------------------------
# at speed 1 the stamp is the wall clock, also after the engine was stopped for a second
lagging() { # the newest stamp lies between the wall clock before and after the request
    t1=$(date +%s.%N); status; t2=$(date +%s.%N)
    python3 -c "import json; t=json.load(open('$tmp/body'))['time']; exit(0 if $t1 - 0.1 < t < $t2 + 0.01 else 1)"
}
until_ok 10 lagging && ok || bad "status.time is not the wall clock at speed 1: $(head -c 100 "$tmp/body")"
kill -STOP "$pid"; sleep 1; kill -CONT "$pid"
until_ok 10 lagging && ok || bad "after a 1 s stop the stamps did not come back to the wall clock"
until_ok 20 "curl -s '$base/api/v1/events?limit=1000' | grep -q '\"kind\":\"clock\"'" && ok || bad "no clock event after the resynchronisation"
# a run faster than real time on this real-time file is refused, before the start and while running
req 409 PUT /api/v1/setpoints -H "$RW" -d '{"speed_factor": 4}'
json "assert 'speed_factor' in d['error']['message'] and 'database of its own' in d['error']['message']"
stop
"$D" --port 0 --db "$db" --speed 4 >/dev/null 2>"$tmp/e"; st=$?
[ "$st" -eq 1 ] && grep -q "holds wall-clock time" "$tmp/e" && ok || bad "speed 4 on a real-time file: exit $st: $(cat "$tmp/e")"
# a row dated 2100 in a real-time file: refused at speed 1, never followed
cp "$db" "$tmp/future.db"
sq "$tmp/future.db" "INSERT INTO raw(channel, t0, n, off, data) SELECT channel, 4102444800, n, off, data FROM raw WHERE t0 = (SELECT max(t0) FROM raw)"
"$D" --port 0 --db "$tmp/future.db" >/dev/null 2>"$tmp/e"; st=$?
[ "$st" -eq 1 ] && grep -q "newest sample (2100-01-01T00:00:00Z) is [0-9]* s ahead of the wall clock" "$tmp/e" && ok ||
    bad "a file dated 2100 at speed 1: exit $st: $(cat "$tmp/e")"
# a simulated file (speed 1000) is refused at speed 1; at speed 4 it continues after its newest sample
start "$tmp/fast.db" --speed 1000 || { finish; exit 1; }
sleep 2
stop
"$D" --port 0 --db "$tmp/fast.db" >/dev/null 2>"$tmp/e"; st=$?
[ "$st" -eq 1 ] && grep -q "holds simulated time" "$tmp/e" && grep -q "s ahead of the wall clock" "$tmp/e" && ok ||
    bad "a simulated file at speed 1: exit $st: $(cat "$tmp/e")"
newest=$(sq "$tmp/fast.db" "SELECT max(t0) FROM raw")
start "$tmp/fast.db" --speed 4 || { finish; exit 1; }
req 200 GET /api/v1/status
json "assert d['time'] > $newest and d['storage']['time_base']=='simulated', (d['time'], $newest)"
req 409 PUT /api/v1/setpoints -H "$RW" -d '{"speed_factor": 1}'
stop

# ---- another process holds the write lock: named, counted, refused, resumed -----------------------
start "$db" || { finish; exit 1; }
eps=$(curl -s "$base/api/v1/setpoints" | python3 -c "import json,sys; print(json.load(sys.stdin)['epsilon'])")
sleep 0.5
python3 -c "
import os, sqlite3, time
c = sqlite3.connect('$db', isolation_level=None)
c.execute('BEGIN IMMEDIATE')
for _ in range(400):  # until the test lets go, 20 s at most
    if os.path.exists('$tmp/unlock'): break
    time.sleep(0.05)
c.execute('COMMIT')" &
locker=$!
until_ok 40 '[ "$(ready_code)" = 503 ]' && ok || bad "/readyz stays 200 while storage fails"
status
json "s=d['storage']; assert s['state']=='error' and 'locked' in s['last_error'] and s['since']>0, s"
# the alarm follows the writer's state within the monitor's 100 ms poll of it
until_ok 20 'status; grep -q "\"alarms\":\[[^]]*\"storage_error\"" "$tmp/body"'
json "assert 'storage_error' in d['alarms'], d['alarms']"
req 503 PUT /api/v1/setpoints -H "$RW" -d '{"epsilon": 3}'
grep -qi '^retry-after: 1' "$tmp/hdr" && ok || bad "503 without Retry-After: $(cat "$tmp/hdr")"
json "assert d['error']['code']=='storage_failed' and 'not applied' in d['error']['message'], d"
touch "$tmp/unlock"
wait "$locker"
until_ok 40 '[ "$(ready_code)" = 200 ]' && ok || bad "/readyz not back after the lock went"
resumed() { curl -s "$base/api/v1/events?limit=1000" >"$tmp/body"; grep -q '"kind":"storage_resumed"' "$tmp/body"; }
until_ok 20 resumed && ok || bad "no storage_resumed event"
json "k=[e['kind'] for e in d['events']]; assert 'storage_failed' in k and 'storage_resumed' in k, k"
json "r=[e for e in d['events'] if e['kind']=='storage_resumed'][-1]; assert 'frames' in r['message'] and 'lost' in r['message'], r"
req 200 GET /api/v1/setpoints
json "assert d['epsilon']==$eps, d" # the refused change was not applied
req 200 GET /metrics
grep -q '^torsiond_storage_frames_lost_total [1-9]' "$tmp/body" && ok || bad "metrics: no frames lost counted"
grep -q '^torsiond_storage_state{state="ok"} 1' "$tmp/body" && ok || bad "metrics: storage state"
stop

# ---- damaged files --------------------------------------------------------------------------------
cp "$db" "$tmp/trunc.db"
truncate -s $(($(stat -c %s "$db") / 2)) "$tmp/trunc.db"
"$D" --port 0 --db "$tmp/trunc.db" >/dev/null 2>"$tmp/e"; st=$?
[ "$st" -eq 1 ] && grep -q "trunc.db is damaged" "$tmp/e" && grep -q ".dump | sed" "$tmp/e" && ok ||
    bad "a truncated file: exit $st: $(cat "$tmp/e")"
# what can be read of it, as the message says, opens
sqlite3 "$tmp/trunc.db" .dump 2>/dev/null | sed 's/^ROLLBACK; -- due to errors$/COMMIT;/' |
    sqlite3 "$tmp/rec.db" 2>/dev/null
start "$tmp/rec.db" || { finish; exit 1; }
stop
# a damaged chunk: the history is answered without it, the skip counted and logged
t0=$(sq "$db" "SELECT t0 FROM raw r WHERE channel = 0 AND n = 1000 AND EXISTS (SELECT 1 FROM raw WHERE channel = 0 AND t0 = r.t0 - 1) AND EXISTS (SELECT 1 FROM raw WHERE channel = 0 AND t0 = r.t0 + 1) ORDER BY t0 DESC LIMIT 1")
[ -n "$t0" ] && ok || bad "no chunk with both neighbours to damage"
sq "$db" "UPDATE raw SET data = x'07' || substr(data, 2) WHERE channel = 0 AND t0 = $t0"
start "$db" || { finish; exit 1; }
req 200 GET "/api/v1/history?channels=motor_speed_rpm&from=$((t0 - 1))&to=$((t0 + 2))&points=30"
json "c=d['channels']['motor_speed_rpm']['count']; assert sum(c[:10])>0 and c[10:20]==[0]*10 and sum(c[20:])>0, c"
req 200 GET /api/v1/status
json "assert d['storage']['bad_chunks']==1, d['storage']"
grep -q "history: skipped 1 damaged chunk(s)" "$tmp/log" && ok || bad "no log line for the damaged chunk: $(tail -3 "$tmp/log")"
stop

# ---- a full disk (tmpfs), when this machine lets the test mount one -------------------------------
mnt="$tmp/mnt"
mkdir -p "$mnt"
if ! mount -t tmpfs -o size=8m tmpfs "$mnt" 2>"$tmp/e"; then
    echo "SKIP: the disk-full case needs a tmpfs mount ($(cat "$tmp/e")); tests/unit/test_writer.c covers its logic"
    mnt=""
else
    start "$mnt/t.db" --speed 10 || { finish; exit 1; }
    sleep 1
    dd if=/dev/zero of="$mnt/fill" bs=64k 2>/dev/null
    until_ok 50 '[ "$(ready_code)" = 503 ]' && ok || bad "/readyz stays 200 on a full disk"
    status
    json "s=d['storage']; assert s['state']=='disk_full' and s['last_error'].startswith('disk full: $mnt/t.db'), s"
    until_ok 20 'status; grep -q "\"alarms\":\[[^]]*\"storage_error\"" "$tmp/body"'
    json "assert 'storage_error' in d['alarms'] and d['storage']['state'] == 'disk_full', d['alarms']"
    grep -q "<3>storage: disk full: $mnt/t.db: database or disk is full" "$tmp/log" && ok || bad "log: $(tail -3 "$tmp/log")"
    req 507 PUT /api/v1/setpoints -H "$RW" -d '{"epsilon": 5}'
    json "assert d['error']['code']=='insufficient_storage' and 'disk full' in d['error']['message'], d"
    sleep 1
    status
    lost1=$(python3 -c "import json; print(json.load(open('$tmp/body'))['storage']['frames_lost'])")
    [ "$lost1" -gt 5000 ] && ok || bad "frames lost while the disk is full: $lost1"
    rm -f "$mnt/fill"
    until_ok 50 '[ "$(ready_code)" = 200 ]' && ok || bad "/readyz not back when space returned"
    req 200 PUT /api/v1/setpoints -H "$RW" -d '{"epsilon": 5}'
    until_ok 20 resumed && ok || bad "no storage_resumed event after the disk full"
    json "k=[e['kind'] for e in d['events']]; assert 'storage_failed' in k and 'storage_resumed' in k, k"
    json "r=[e for e in d['events'] if e['kind']=='storage_resumed'][-1]['message']; assert 'disk full' in r and 'frames' in r, r"
    stop
    # exact counts: taken = stored + lost, and the file holds exactly the frames stored
    line=$(grep 'frames taken from the engine' "$tmp/log")
    taken=$(echo "$line" | sed 's/.*: \([0-9]*\) frames taken.*/\1/')
    stored=$(echo "$line" | sed 's/.*engine: \([0-9]*\) stored.*/\1/')
    lost=$(echo "$line" | sed 's/.* stored, \([0-9]*\) lost.*/\1/')
    infile=$(sq "$mnt/t.db" "SELECT sum(count) FROM rollup_1s WHERE channel = 0")
    [ "$((stored + lost))" -eq "$taken" ] && [ "$infile" -eq "$stored" ] && [ "$lost" -ge "$lost1" ] && ok ||
        bad "counts: taken $taken, stored $stored, lost $lost, in the file $infile ($line)"
    gap=$(sq "$mnt/t.db" "SELECT message FROM events WHERE kind = 'storage_resumed' ORDER BY id DESC LIMIT 1")
    g0=$(echo "$gap" | sed 's/.*stamped \([0-9.]*\) .*/\1/') g1=$(echo "$gap" | sed 's/.* to \([0-9.]*\) (.*/\1/')
    inside=$(sq "$mnt/t.db" "SELECT count(*) FROM raw WHERE channel = 0 AND t0 > $g0 + 1 AND t0 < $g1 - 1")
    [ "$inside" -eq 0 ] && ok || bad "$inside chunks inside the recorded gap $g0 .. $g1"
    umount "$mnt" && mnt=""
fi

finish
