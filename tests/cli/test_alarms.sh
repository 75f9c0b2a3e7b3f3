#!/bin/sh
# Alarms against the real daemon (docs/operations.md, "Alarms"): bad alarm
# definitions refused with exit 2 naming the key; the definitions served
# with thresholds in N m and M_n; a resonance (load k = 0.425, damping off)
# raises the input-shaft peak-to-peak alarm no earlier than its on-delay and
# keeps it raised, no flicker, while it lasts (polled every 100 ms); back to
# the nominal load it clears after the off-delay and stays
# cleared-unacknowledged until an acknowledgement, refused without a token
# (401) and with a read-only one (403), audited with the token's name; the
# raise, clear and ack are events (SQLite, GET /api/v1/events, the stream)
# and /metrics gauges. The raise comes at most 3 s after its on-delay (1 s
# windows: the first window wholly beyond the threshold ends up to 2 s after
# the change), the clear likewise after its off-delay.
set -u
. "$(dirname "$0")/lib.sh"
D=${TORSIOND:-build/torsiond}
printf 'ops rw-secret-token-alarms rw\nviewer ro-secret-token-alarms ro\n' >"$tmp/tokens"
chmod 600 "$tmp/tokens"
RW="Authorization: Bearer rw-secret-token-alarms"
RO="Authorization: Bearer ro-secret-token-alarms"
pid=""
cleanup() { [ -n "$pid" ] && kill "$pid" 2>/dev/null && wait "$pid" 2>/dev/null; rm -rf "$tmp"; }
trap cleanup EXIT
req() { # req EXPECTED_STATUS METHOD PATH [curl args...]: body in $tmp/body
    want=$1 m=$2 p=$3; shift 3
    got=$(curl -s -m 10 -o "$tmp/body" -w '%{http_code}' -X "$m" "$base$p" "$@")
    if [ "$got" = "$want" ]; then ok; else bad "$m $p -> $got, want $want: $(head -c 300 "$tmp/body")"; fi
}
json() { python3 -c "import json,sys; d=json.load(open('$tmp/body')); $1" && ok || bad "json check failed: $1 on $(head -c 600 "$tmp/body")"; }
# One phase in one process (a loaded machine starts python slowly): phase BASE ID [BODY]
# POSTs BODY (a scenario, when given) and notes the time before it as t0, polls the
# alarm ID every 100 ms until its state is WANT (at most WITHIN s), then for HOLD s
# more; prints {"t0", "reached", "states": ["state/raises", ...]} into $tmp/body.
cat >"$tmp/phase.py" <<'PY'
import json, sys, time, urllib.request
base, aid, want, within, hold, body, tok = sys.argv[1:8]
def get():
    with urllib.request.urlopen(base + "/api/v1/alarms", timeout=5) as r:
        return [a for a in json.load(r)["alarms"] if a["id"] == aid][0]
t0 = time.time()
if body:
    rq = urllib.request.Request(base + "/api/v1/scenario", data=body.encode(), method="POST",
                                headers={"Authorization": "Bearer " + tok})
    urllib.request.urlopen(rq, timeout=10).read()
reached, end = None, t0 + float(within)
while time.time() < end:
    if get()["state"] == want:
        reached = time.time()
        break
    time.sleep(0.1)
states = []
end = time.time() + float(hold)
while reached and time.time() < end:
    a = get()
    states.append("%s/%d" % (a["state"], a["raises"]))
    time.sleep(0.1)
print(json.dumps({"t0": t0, "reached": reached, "states": sorted(set(states)), "n": len(states), "alarm": get()}))
PY
phase() { python3 "$tmp/phase.py" "$base" "$@" rw-secret-token-alarms >"$tmp/body" 2>"$tmp/err" || bad "phase $*: $(tail -3 "$tmp/err")"; }

# ---- bad definitions: exit 2, the key named ----------------------------------------------------
conf() { printf '%s\n' "$@" >"$tmp/c.conf"; }
conf 'alarm.shaft_in_pp_high = quantity=shaft_in_pp threshold=abc'
expect 2 "c.conf:1: alarm.shaft_in_pp_high: threshold: expected a number, got 'abc'" \
    "$D" --config "$tmp/c.conf" --check-config
conf '# x' 'alarm.wobble = quantity=torque threshold=1'
expect 2 "c.conf:2: alarm.wobble: quantity: unknown 'torque'" "$D" --config "$tmp/c.conf" --check-config
conf 'alarm.nothing = off'
expect 2 "alarm.nothing = off: no default alarm nothing" "$D" --config "$tmp/c.conf" --check-config
conf 'alarm.Bad = quantity=shaft_in_pp threshold=1'
expect 2 "alarm.Bad: id 'Bad'" "$D" --config "$tmp/c.conf" --check-config
conf 'alarm.x = quantity=shaft_in_pp threshold=1 unit=Nm'
expect 2 "alarm.x: unit: shaft_in_pp is in Mn, got 'Nm'" "$D" --config "$tmp/c.conf" --check-config
conf 'alarm.x = quantity=shaft_in_pp threshold=1' 'alarm.x = quantity=shaft_in_pp threshold=2'
expect 2 "c.conf:2: alarm.x given twice (first at line 1)" "$D" --config "$tmp/c.conf" --check-config
conf 'alarm.x = quantity=shaft_in_pp threshold=1 on_delay_s=-1'
expect 2 "alarm.x: on_delay_s: must be in [0, 3600], got -1" "$D" --config "$tmp/c.conf" --check-config

# ---- the daemon, damping off, one alarm added and one dropped ----------------------------------
conf 'alarm.tool_rms_high = quantity=shaft_out_rms threshold=50 unit=Mn severity=critical' \
    'alarm.speed_low = off'
expect 0 "" "$D" --config "$tmp/c.conf" --check-config --db "$tmp/t.db"
"$D" --config "$tmp/c.conf" --port 0 --db "$tmp/t.db" --token-file "$tmp/tokens" --damping off \
    2>"$tmp/log" &
pid=$!
if ! wait_ready "$tmp/log"; then
    bad "daemon did not become ready: $not_ready"
    finish
    exit 1
fi
req 200 GET /api/v1/alarms/config
json "a = {x['id']: x for x in d['alarms']}; assert d['Mn_Nm'] == 143 and 'speed_low' not in a; \
t = a['tool_rms_high']; assert t['severity'] == 'critical' and t['threshold_Nm'] == 50 * 143 and t['threshold_Mn'] == 50; \
p = a['shaft_in_pp_high']; assert p['threshold_Nm'] == p['threshold'] * 143 and p['on_delay_s'] == 2 and p['off_delay_s'] == 5, p"
on=$(python3 -c "import json; print([a for a in json.load(open('$tmp/body'))['alarms'] if a['id']=='shaft_in_pp_high'][0]['on_delay_s'])")
off=$(python3 -c "import json; print([a for a in json.load(open('$tmp/body'))['alarms'] if a['id']=='shaft_in_pp_high'][0]['off_delay_s'])")
req 405 GET /api/v1/alarms/shaft_in_pp_high/ack
req 404 POST /api/v1/alarms/shaft_in_pp_high/frobnicate -H "$RW"

# nominal running (start-up over): no torque alarm
sleep 3
req 200 GET /api/v1/alarms
json "a = {x['id']: x for x in d['alarms']}; \
assert all(a[i]['state'] == 'normal' for i in ('shaft_in_pp_high', 'shaft_out_pp_high', 'shaft_in_pp_critical')), a; \
assert a['shaft_in_pp_high']['current'] < 1 and a['shaft_in_pp_high']['value'] is None"

# ---- resonance: raised within its on-delay, and held --------------------------------------------
# raised within 8 s of the scenario, then polled every 100 ms for 6 s
phase shaft_in_pp_high active_unacked 8 6 '{"load":{"k":0.425}}'
json "assert d['reached'], 'not raised within 8 s'; a = d['alarm']; dt = a['raised_t'] - d['t0']; \
assert $on - 0.05 <= dt <= $on + 3, ('raised after', dt); assert a['value'] > a['threshold'] and a['severity'] == 'warning'; \
assert abs(a['value_Nm'] - a['value'] * 143) < 1e-6, a; \
assert d['states'] == ['active_unacked/1'] and d['n'] >= 10, ('flicker or too few polls', d['states'], d['n'])"
req 200 GET /api/v1/status
json "assert 'shaft_in_pp_high' in d['alarms'] and 'shaft_in_pp_high' in d['alarms_unacknowledged'], d['alarms']"
req 200 GET /metrics
grep -q '^torsiond_alarm_active{alarm="shaft_in_pp_high",severity="warning"} 1$' "$tmp/body" && ok ||
    bad "metrics: $(grep 'alarm_active' "$tmp/body" | head -3)"
grep -q '^torsiond_alarm_unacknowledged{alarm="shaft_in_pp_high",severity="warning"} 1$' "$tmp/body" && ok ||
    bad "metrics unacknowledged: $(grep 'alarm_unack' "$tmp/body" | head -3)"

# acknowledgement refused without a token and with a read-only one: nothing changes
req 401 POST /api/v1/alarms/shaft_in_pp_high/ack
req 403 POST /api/v1/alarms/shaft_in_pp_high/ack -H "$RO"
json "assert 'read-only' in d['error']['message']"
req 200 GET /api/v1/alarms
json "a = [x for x in d['alarms'] if x['id'] == 'shaft_in_pp_high'][0]; assert a['state'] == 'active_unacked', a"

# ---- the nominal load again: cleared after the off-delay, latched until acknowledged -----------
# cleared within 12 s of the scenario, then held cleared_unacked for 1 s
phase shaft_in_pp_high cleared_unacked 12 1 '{"load":{"k":1}}'
json "assert d['reached'], ('not cleared within 12 s', d['alarm']); a = d['alarm']; dt = a['cleared_t'] - d['t0']; \
assert $off - 0.05 <= dt <= $off + 3, ('cleared after', dt); assert a['acked_by'] is None, a; \
assert d['states'] == ['cleared_unacked/1'], d['states']"
req 200 GET /api/v1/status
json "assert 'shaft_in_pp_high' not in d['alarms'] and 'shaft_in_pp_high' in d['alarms_unacknowledged'], d"

# the acknowledgement, with a stream open to see it
curl -s -N -m 2 "$base/api/v1/stream" >"$tmp/sse" 2>/dev/null &
spid=$!
sleep 0.5
req 200 POST /api/v1/alarms/shaft_in_pp_high/ack -H "$RW"
json "assert d['state'] == 'normal' and d['acked_by'] == 'ops' and d['id'] == 'shaft_in_pp_high', d"
wait "$spid" 2>/dev/null
grep -q '^event: alarm$' "$tmp/sse" && grep -q '"kind":"alarm_ack","id":"shaft_in_pp_high"' "$tmp/sse" && ok ||
    bad "no alarm_ack on the stream: $(grep -A1 'event: alarm' "$tmp/sse" | head -4)"
req 409 POST /api/v1/alarms/shaft_in_pp_high/ack -H "$RW"
json "assert d['error']['code'] == 'conflict' and 'nothing to acknowledge' in d['error']['message']"
req 404 POST /api/v1/alarms/no_such_alarm/ack -H "$RW"
json "assert d['error']['code'] == 'not_found' and 'alarms.no_such_alarm' in d['error']['message']"
req 200 GET /api/v1/audit
json "r = [x for x in d['audit'] if x['field'] == 'alarm.shaft_in_pp_high']; \
assert len(r) == 1 and r[0]['token'] == 'ops' and 'cleared_unacked' in r[0]['old'] and 'normal' in r[0]['new'], r"

# ---- events: raise, clear, ack with the value and the threshold ---------------------------------
sleep 0.5 # the writer commits every 200 ms
req 200 GET "/api/v1/events?limit=1000&order=asc"
json "e = [x for x in d['events'] if x['kind'].startswith('alarm_') and 'shaft_in_pp_high' in x['message']]; \
k = [x['kind'] for x in e]; assert k == ['alarm_raise', 'alarm_clear', 'alarm_ack'], k; \
assert 'Mn' in e[0]['message'] and 'N m' in e[0]['message'] and '> 3 Mn' in e[0]['message'], e[0]; \
assert 'acknowledged by ops' in e[2]['message'], e[2]"
sqlite3 -cmd '.timeout 2000' "$tmp/t.db" "select kind from events where kind like 'alarm_%' and message like 'shaft_in_pp_high%';" >"$tmp/q" 2>&1
[ "$(tr '\n' ' ' <"$tmp/q")" = "alarm_raise alarm_clear alarm_ack " ] && ok || bad "SQLite events: $(cat "$tmp/q")"
req 200 GET /metrics
grep -q '^torsiond_alarm_active{alarm="shaft_in_pp_high",severity="warning"} 0$' "$tmp/body" &&
    grep -q '^torsiond_alarm_unacknowledged{alarm="shaft_in_pp_high",severity="warning"} 0$' "$tmp/body" &&
    grep -q '^torsiond_alarm_raises_total{alarm="shaft_in_pp_high",severity="warning"} 1$' "$tmp/body" && ok ||
    bad "metrics after the ack: $(grep 'shaft_in_pp_high' "$tmp/body")"
if command -v promtool >/dev/null 2>&1; then
    promtool check metrics <"$tmp/body" >"$tmp/pt" 2>&1 && ok || bad "promtool check metrics: $(cat "$tmp/pt")"
fi

# ---- shelving -----------------------------------------------------------------------------------
req 400 POST /api/v1/alarms/shaft_out_pp_high/shelve -H "$RW" -d '{"duration_s": 0}'
json "assert 'shelve.duration_s' in d['error']['message']"
req 400 POST /api/v1/alarms/shaft_out_pp_high/shelve -H "$RW" -d '{"duration_s": 60}x'
req 401 POST /api/v1/alarms/shaft_out_pp_high/shelve -d '{"duration_s": 60}'
req 200 POST /api/v1/alarms/shaft_out_pp_high/shelve -H "$RW" -d '{"duration_s": 60}'
json "assert d['state'] == 'shelved' and d['shelved_by'] == 'ops' and d['shelved_until'] > 0, d"

kill "$pid" && wait "$pid"
pid=""
finish
