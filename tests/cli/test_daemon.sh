#!/bin/sh
# Integration tests: start the real torsiond on a free port with a temporary
# database and drive it over HTTP with curl (every route, the bad-input
# matrix, audit, history, graceful shutdown, kill -9 and restart).
set -u
. "$(dirname "$0")/lib.sh"
D=${TORSIOND:-build/torsiond}
db="$tmp/t.db"
printf 'ops %s rw\nviewer %s ro\n' "rw-secret-token-0123" "ro-secret-token-0123" >"$tmp/tokens"
chmod 600 "$tmp/tokens" # a token file others can read is refused
RW="Authorization: Bearer rw-secret-token-0123"
RO="Authorization: Bearer ro-secret-token-0123"

start() { # start [extra flags...]: sets $pid and $base
    "$D" --port 0 --db "$db" --token-file "$tmp/tokens" --speed 4 "$@" 2>"$tmp/log" &
    pid=$!
    wait_ready "$tmp/log" && return 0
    bad "daemon did not become ready: $not_ready"
    return 1
}

# req EXPECTED_STATUS METHOD PATH [curl args...]: body in $tmp/body
req() {
    want=$1 m=$2 p=$3; shift 3
    got=$(curl -s -o "$tmp/body" -D "$tmp/hdr" -w '%{http_code}' -X "$m" "$base$p" "$@")
    if [ "$got" = "$want" ]; then ok; else bad "$m $p -> $got, want $want: $(head -c 300 "$tmp/body")"; fi
}
body_has() { grep -qF -- "$1" "$tmp/body" && ok || bad "body lacks '$1': $(head -c 300 "$tmp/body")"; }
json() { python3 -c "import json,sys; d=json.load(open('$tmp/body')); $1" && ok || bad "json check failed: $1 on $(head -c 300 "$tmp/body")"; }

start --static-dir web || { finish; exit 1; }

# the dashboard's files are served with their types
req 200 GET /
body_has "<html"
grep -qi '^content-type: text/html' "$tmp/hdr" && ok || bad "/ content type"
req 200 GET /app.js
grep -qi '^content-type: .*javascript' "$tmp/hdr" && ok || bad "/app.js content type"
req 400 GET "/../Makefile" --path-as-is
if command -v node >/dev/null 2>&1; then
    node --check web/app.js && ok || bad "web/app.js does not parse"
fi

# reads
req 200 GET /livez
req 200 GET /api/v1/status
json "assert d['source']=='simulation' and 'motor_speed_rpm' in d['channels'] and d['engine']['periods']>0"
json "assert d['shaft_torque_1s']['Mn_Nm']==143, d['shaft_torque_1s']"
json "e=d['engine']; assert e['spin_us']==100 and e['cpu'] is None and 0<e['window_s']<=20 and e['jitter_p50_us']<=e['jitter_p99_us']<=e['jitter_max_us']+1<=e['jitter_max_since_start_us']+1 and e['window_overruns']<=e['overruns'] and 0<=e['overruns_late']<=e['overruns'] and e['frames_dropped']==0 and e['storage_held_s']>=0, e"
req 200 GET /api/v1/channels
json "assert len(d['channels'])>=11 and all({'name','unit','rate_hz'}<=set(c) for c in d['channels'])"
req 200 GET /api/v1/model/eigen
json "assert abs(d['elastic'][4]['frequency_hz']-92.248)<0.01"
req 200 GET /api/v1/setpoints
etag=$(sed -n 's/^[Ee][Tt]ag: *\(.*\)\r$/\1/p' "$tmp/hdr")
[ -n "$etag" ] && ok || bad "no ETag on GET /api/v1/setpoints"
# the ranges a PUT is checked against, discoverable; every setpoint has a schema
req 200 GET /api/v1/setpoints/schema
json "p=d['properties']; e=p['epsilon']; c=p['damping_Nspm']; k=p['load']['properties']['k']; assert (e['minimum'],e['maximum'],e['unit'])==(0.001,100,'1') and (c['minimum'],c['maximum'],c['unit'])==(0,5000,'N s/m') and (k['minimum'],k['maximum'])==(0.001,100) and p['damping_mode']['enum']==['off','constant','semi-active'], d"
cp "$tmp/body" "$tmp/schema"
req 200 GET /api/v1/setpoints
python3 -c "import json; s=json.load(open('$tmp/schema'))['properties']; v=json.load(open('$tmp/body')); assert set(v)==set(s) and set(v['load'])==set(s['load']['properties']), (sorted(v), sorted(s))" && ok || bad "setpoints and their schema differ"
req 400 PUT /api/v1/setpoints -H "$RW" -d '{"epsilon": 0.0009}'
body_has "setpoints.epsilon: must be in [0.001, 100], got 0.0009"
req 200 GET /metrics
body_has "torsiond_engine_periods_total"
body_has 'torsiond_engine_overruns_total{cause="wakeup"}'
body_has "torsiond_storage_frames_total"
if command -v promtool >/dev/null 2>&1; then
    promtool check metrics <"$tmp/body" >"$tmp/pt" 2>&1 && ok || bad "promtool check metrics: $(cat "$tmp/pt")"
fi

# errors on every route
req 404 GET /api/v1/nope
json "assert d['error']['code'] and d['error']['message']"
req 405 DELETE /api/v1/status
json "assert 'error' in d"

# writes: auth matrix, validation, ETag
req 401 PUT /api/v1/setpoints -d '{"damping_mode":"off"}'
req 403 PUT /api/v1/setpoints -H "$RO" -d '{"damping_mode":"off"}'
req 400 PUT /api/v1/setpoints -H "$RW" -d '{"epsilon": -1}'
body_has "setpoints.epsilon"
req 400 PUT /api/v1/setpoints -H "$RW" -d '{"epsilonn": 1}'
body_has "setpoints.epsilonn: unknown field"
req 400 PUT /api/v1/setpoints -H "$RW" -d '{"damping_Nspm": "lots"}'
body_has "setpoints.damping_Nspm: must be a number"
req 400 PUT /api/v1/setpoints -H "$RW" -d '{not json'
req 200 PUT /api/v1/setpoints -H "$RW" -H "If-Match: $etag" -d '{"damping_mode":"constant","damping_Nspm":777}'
req 412 PUT /api/v1/setpoints -H "$RW" -H "If-Match: $etag" -d '{"damping_Nspm":778}'
sleep 0.3
req 200 GET /api/v1/status
json "assert d['damping']['mode']=='constant' and abs(d['damping']['command_Nspm']-777)<1e-6, d['damping']"
req 202 POST /api/v1/scenario -H "$RW" -d '{"load": {"k": 0.425}}'
req 400 POST /api/v1/scenario -H "$RW" -d '{"action": "explode"}'
req 202 POST /api/v1/scenario -H "$RW" -d '{"action": "startup"}'
sleep 1.2
req 200 GET "/api/v1/audit"
# old and new are JSON values: numbers, strings, the load object
json "a=d['audit']; assert any(r['field']=='damping_Nspm' and r['new']==777 and r['token']=='ops' for r in a), a"
json "a=d['audit']; assert any(r['field']=='damping_mode' and isinstance(r['old'],str) and r['new']=='constant' for r in a), a"
json "a=d['audit']; assert any(r['field']=='load' and r['new']['k']==0.425 and isinstance(r['old'],dict) for r in a), a"
json "a=d['audit']; assert any(r['field']=='scenario' and r['new']=='startup' for r in a), a"
req 200 GET "/api/v1/events"
json "assert any(e['kind']=='startup' for e in d['events'])"
# newest first by default, the next page before the last id; kinds, times; the old cursor
req 200 GET "/api/v1/events?limit=1"
json "e=d['events']; assert d['order']=='desc' and len(e)==1 and d['next']=={'before':e[0]['id']}, d"
first=$(python3 -c "import json; print(json.load(open('$tmp/body'))['events'][0]['id'])")
req 200 GET "/api/v1/events?before=$first&limit=1000"
json "e=d['events']; assert all(x['id']<$first for x in e) and [x['id'] for x in e]==sorted((x['id'] for x in e), reverse=True) and d['next'] is None, d"
req 200 GET "/api/v1/events?kind=startup,mode&from=1970-01-01T00:00:00Z&to=now%2B1d"
json "e=d['events']; assert e and all(x['kind'] in ('startup','mode') for x in e), d"
req 200 GET "/api/v1/events?kind=startup&to=1970-01-02T00:00:00Z"
json "assert d['events']==[] and d['next'] is None, d"
req 200 GET "/api/v1/events?after=0&limit=1000"
json "e=d['events']; assert d['order']=='asc' and e and [x['id'] for x in e]==sorted(x['id'] for x in e), d"
req 400 GET "/api/v1/events?from=yesterday"
body_has "from: 'yesterday' is not a time"
req 400 GET "/api/v1/events?kind=a;b"
body_has "kind: 'a;b' is not an event kind"

# history: the damping channel shows the change; bad requests. At --speed 4 the frames' time
# runs ahead of the wall clock, the further the longer the test has taken (a loaded machine):
# the window is around the newest frame's time, not the wall clock's
req 200 GET /api/v1/status
now=$(python3 -c "import json; print(int(json.load(open('$tmp/body'))['time']))")
req 200 GET "/api/v1/history?channels=damping_cmd_Nspm,motor_speed_rpm&from=$((now-30))&to=$((now+60))&points=50"
json "c=d['channels']['damping_cmd_Nspm']['max']; assert any(v is not None and abs(v-777)<1e-3 for v in c), c"
req 200 GET "/api/v1/history?channels=motor_speed_rpm&from=$((now-30))&to=$((now+60))&points=10&format=csv"
head -1 "$tmp/body" | grep -q '^t,motor_speed_rpm_count' && ok || bad "history csv header: $(head -1 "$tmp/body")"
grep -qi "^content-disposition: attachment; filename=\"torsiond-history-$(date -u -d @$((now-30)) +%Y%m%dT%H%M%SZ)-$(date -u -d @$((now+60)) +%Y%m%dT%H%M%SZ).csv\"" "$tmp/hdr" &&
    ok || bad "history csv Content-Disposition: $(grep -i disposition "$tmp/hdr")"
# what t means, the bucket width and the units; RFC 3339 and relative times
req 200 GET "/api/v1/history?channels=damping_cmd_Nspm,motor_speed_rpm&from=$(date -u -d @$((now-30)) +%Y-%m-%dT%H:%M:%S.5Z)&to=$(date -u -d @$((now+60)) +%Y-%m-%dT%H:%M:%S%%2B00:00)&points=45"
json "assert d['t_is']=='start' and d['units']=={'damping_cmd_Nspm':'N s/m','motor_speed_rpm':'rpm'} and d['from']==$now-29.5 and abs(d['bucket_s']*45-(d['to']-d['from']))<1e-6 and d['t'][0]==d['from'], d"
req 400 GET "/api/v1/history?channels=motor_speed_rpm&from=now-1x&to=now"
body_has "from: the unit after 1 must be one of s, m, h, d, got 'x'"
req 400 GET "/api/v1/history?channels=motor_speed_rpm&from=2026-02-30T00:00:00Z&to=now"
body_has "from: day 30 is not in 01..28 (2026-02)"
req 400 GET "/api/v1/history?channels=nope&from=$((now-30))&to=$now"
req 400 GET "/api/v1/history?channels=motor_speed_rpm&from=$now&to=$((now-30))"
req 400 GET "/api/v1/history?channels=motor_speed_rpm&from=$((now-30))&to=$now&points=0"
req 400 GET "/api/v1/history?from=$((now-30))&to=$now"

# graceful shutdown: exit 0 within 2 s, clean marker, integrity ok
t0=$(date +%s%N)
kill -TERM "$pid"; wait "$pid"; st=$?
ms=$(( ($(date +%s%N) - t0) / 1000000 ))
[ "$st" -eq 0 ] && ok || bad "SIGTERM exit status $st"
[ "$ms" -lt 2000 ] && ok || bad "shutdown took $ms ms"
[ "$(sqlite3 "$db" 'PRAGMA integrity_check;')" = ok ] && ok || bad "integrity_check after clean stop"

# restart after a clean stop: no crash reported; then kill -9
start || { finish; exit 1; }
req 200 GET /api/v1/status
json "assert d['crashed_last_run'] is False"
sleep 1
# every committed chunk (second, channel) with its sample count and 1 s rollup, as a reader sees it
snap() { sqlite3 "$db" "SELECT r.t0, r.channel, r.n, length(r.data), COALESCE(s.count, -1) FROM raw r LEFT JOIN rollup_1s s ON s.channel = r.channel AND s.t = r.t0 ORDER BY r.t0, r.channel;"; }
snap >"$tmp/before"
kill -9 "$pid"; wait "$pid" 2>/dev/null
[ "$(sqlite3 "$db" 'PRAGMA integrity_check;')" = ok ] && ok || bad "integrity_check after kill -9"
snap >"$tmp/after"
# each chunk committed before the kill is still there, with at least its samples; complete
# seconds (those with a rollup) unchanged
awk -F'|' 'NR == FNR { n[$1 "|" $2] = $3; full[$1 "|" $2] = ($5 >= 0) ? $0 : ""; total++; next }
     { k = $1 "|" $2; if (k in n) { seen++; if ($3 < n[k] || (full[k] != "" && full[k] != $0)) bad++ } }
     END { exit !(seen == total && seen > 0 && !bad) }' "$tmp/before" "$tmp/after" && ok ||
    bad "chunks before kill: $(wc -l <"$tmp/before"), after: $(wc -l <"$tmp/after")"
start || { finish; exit 1; }
req 200 GET /api/v1/status
json "assert d['crashed_last_run'] is True"
sleep 1
req 200 GET /api/v1/status
# at speed 4 the stored time ran ahead of the clock: the restart continues after it
json "s=d['storage']; assert s['errors']==0 and s['frames']>1000 and s['samples']==11*s['frames'], s"
grep -q "did not shut down cleanly" "$tmp/log" && ok || bad "crash not logged"
kill -TERM "$pid"; wait "$pid"

# configuration errors exit 2 with a message
"$D" --port 99999 >/dev/null 2>"$tmp/e"; [ $? -eq 2 ] && grep -q "port: must be in" "$tmp/e" && ok || bad "--port 99999"
"$D" --speed abc >/dev/null 2>"$tmp/e"; [ $? -eq 2 ] && grep -q "expected a number" "$tmp/e" && ok || bad "--speed abc"
"$D" --frobnicate >/dev/null 2>"$tmp/e"; [ $? -eq 2 ] && ok || bad "unknown flag"
"$D" --spin-us 900 >/dev/null 2>"$tmp/e"; [ $? -eq 2 ] && grep -q "spin_us: must be in \[0, 500\], got 900" "$tmp/e" && ok || bad "--spin-us 900: $(cat "$tmp/e")"
"$D" --engine-cpu 1023 --db "$tmp/x.db" >/dev/null 2>"$tmp/e"; [ $? -eq 2 ] && grep -q "engine_cpu: CPU 1023 is not one this process may run on" "$tmp/e" && ok || bad "--engine-cpu 1023: $(cat "$tmp/e")"
"$D" --engine-cpu 0 --check-config --port 0 --db "$tmp/x.db" >/dev/null 2>&1 && ok || bad "--engine-cpu 0 --check-config"
"$D" --check-config --port 0 --db "$tmp/x.db" >/dev/null 2>&1 && ok || bad "--check-config"
"$D" --help | grep -q "usage: torsiond" && ok || bad "--help"
printf 'port = 80x\n' >"$tmp/bad.conf"
"$D" --config "$tmp/bad.conf" >/dev/null 2>"$tmp/e"; [ $? -eq 2 ] && grep -q "bad.conf:1: port" "$tmp/e" && ok || bad "bad config file: $(cat "$tmp/e")"

finish
