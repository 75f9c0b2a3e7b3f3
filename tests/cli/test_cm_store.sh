#!/bin/sh
# Condition monitoring's stored series against the real daemon (docs/fatigue.md,
# "Since a date, across restarts"): bad values of cm_store_s, retention_cm_s
# and fatigue_since refused by --check-config naming the key; rows appear
# every cm_store_s of frame time and the sqlite3 shell reads them in the live
# file; GET /api/v1/fatigue/history and /api/v1/modes/history give those rows;
# after a kill -9 the damage resumes from the newest stored row (not 0); a
# fatigue_since inside the records counts from the row at or before it, one
# before the records from the first, one in the future from the run's start,
# each said in counted_from and counted_from_note; bad parameters are 400s
# naming them; with condition_monitoring = false the routes answer 503.
set -u
. "$(dirname "$0")/lib.sh"
D=${TORSIOND:-build/torsiond}
SPEED=10
db="$tmp/t.db"
pid=""
cleanup() { [ -n "$pid" ] && kill "$pid" 2>/dev/null && wait "$pid" 2>/dev/null; rm -rf "$tmp"; }
trap cleanup EXIT
req() { # req EXPECTED_STATUS PATH [NAME]: body in $tmp/body and, with NAME, in $tmp/NAME.json
    got=$(curl -s -m 10 -o "$tmp/body" -w '%{http_code}' "$base$2")
    if [ "$got" = "$1" ]; then ok; else bad "GET $2 -> $got, want $1: $(head -c 300 "$tmp/body")"; fi
    [ $# -lt 3 ] || cp "$tmp/body" "$tmp/$3.json"
}
# python checks (one interpreter for many: it starts in about 0.5 s here); B('x') is $tmp/x.json,
# d the last body; an assertion that fails is reported with the bodies named in it
json() { python3 -c "import json,sys,math
B = lambda n: json.load(open('$tmp/' + n + '.json'))
d = json.load(open('$tmp/body'))
$1" && ok || bad "json check failed: $1 on $(head -c 600 "$tmp/body")"; }
err() { # err NAME MESSAGE_PREFIX: the 400 body NAME's message starts with it
    printf '%s\t%s\n' "$1" "$2" >>"$tmp/errs"
}
conf() { printf '%s\n' "$@" >"$tmp/c.conf"; }
q() { sqlite3 "$db" "$1"; }
DMG="SELECT count(*) FROM cm_series c JOIN cm_series_names n ON n.id = c.series WHERE n.name = 'fatigue.shaft_out.damage'"
rows() { q "$DMG" 2>/dev/null || echo 0; }
# waits (at most $2 s of wall time) until the file holds $1 damage rows of shaft_out
wait_rows() {
    i=0
    while [ "$i" -lt $(($2 * 10)) ]; do
        [ "$(rows)" -ge "$1" ] && return 0
        sleep 0.1; i=$((i + 1))
    done
    return 1
}
start() { # start [extra config lines...]: the daemon on $db, ready
    conf 'cm_store_s = 2' "$@"
    "$D" --config "$tmp/c.conf" --port 0 --db "$db" --damping off --speed $SPEED 2>"$tmp/log" &
    pid=$!
    wait_ready "$tmp/log" || { bad "daemon did not become ready: $not_ready"; finish; exit 1; }
}
# GET /api/v1/fatigue once it has a first evaluation
fatigue() {
    i=0
    while [ "$i" -lt 50 ]; do
        curl -s -m 5 -o "$tmp/body" "$base/api/v1/fatigue"
        python3 -c "import json; import sys; sys.exit(0 if json.load(open('$tmp/body'))['t'] else 1)" 2>/dev/null && return 0
        sleep 0.1; i=$((i + 1))
    done
    return 1
}

# ---- configuration --------------------------------------------------------------------------
conf 'cm_store_s = 0.5'
expect 2 "cm_store_s: must be in [1, 3600], got 0.5" "$D" --config "$tmp/c.conf" --check-config
conf 'retention_cm_s = -1'
expect 2 "retention_cm_s: must be > 0, got -1" "$D" --config "$tmp/c.conf" --check-config
conf 'fatigue_since = 2026-01-01'
expect 2 "fatigue_since: expected an RFC 3339 time such as 2026-01-01T00:00:00Z, got '2026-01-01'" \
    "$D" --config "$tmp/c.conf" --check-config
conf 'fatigue_since = 2026-13-01T00:00:00Z'
expect 2 "fatigue_since: month 13 is not in 01..12" "$D" --config "$tmp/c.conf" --check-config
conf 'fatigue_initial.shaft_in = -0.1'
expect 2 "fatigue_initial.shaft_in: expected a damage >= 0 (a number), got '-0.1'" \
    "$D" --config "$tmp/c.conf" --check-config
conf 'fatigue_initial.keyseat = 0.1'
expect 2 "fatigue_initial.keyseat: the plant has no section keyseat (it has shaft_in, shaft_out)" \
    "$D" --config "$tmp/c.conf" --check-config --port 0 --db "$tmp/check.db"

# ---- run 1: rows appear, the shell reads them live, the history routes give them -------------
start
wait_rows 6 15 || bad "fewer than 6 damage rows after 15 s: $(rows)"
q "SELECT name FROM cm_series_names ORDER BY name" >"$tmp/names"
for n in fatigue.shaft_in.damage fatigue.shaft_out.damage_closed fatigue.shaft_out.damage_rate_per_h \
    mode.housing_angle_rad.1.freq_hz mode.housing_angle_rad.2.damping_ratio mode.shaft_in_torque_Nm.1.freq_hz; do
    grep -qx "$n" "$tmp/names" && ok || bad "no series $n in: $(tr '\n' ' ' <"$tmp/names")"
done
# rows every cm_store_s (2 s) of frame time: consecutive rows 2 s apart (the first at the first evaluation)
gaps=$(q "SELECT group_concat(d) FROM (SELECT t - lag(t) OVER (ORDER BY t) AS d FROM cm_series c
  JOIN cm_series_names n ON n.id = c.series WHERE n.name = 'fatigue.shaft_out.damage' ORDER BY t LIMIT -1 OFFSET 2)")
python3 -c "g = [int(x) for x in '$gaps'.split(',')]; assert g and all(1000 <= x <= 3000 for x in g), g" &&
    ok || bad "rows not every 2 s of frame time: $gaps"
# the file's rows first, in one read (a row committed between two reads, or after the request,
# would make them disagree): the answer holds at least these
both=$(q "SELECT count(*) || ' ' || (SELECT c.value FROM cm_series c JOIN cm_series_names n ON n.id = c.series
  WHERE n.name = 'fatigue.shaft_out.damage' ORDER BY t DESC LIMIT 1) FROM cm_series c
  JOIN cm_series_names n ON n.id = c.series WHERE n.name = 'fatigue.shaft_out.damage'")
n_file=${both% *} last_file=${both#* }
req 200 "/api/v1/fatigue/history?from=2020-01-01T00:00:00Z&to=now%2B10d&points=10000"
json "s = {x['name']: x for x in d['sections']}; assert set(s) == {'shaft_in', 'shaft_out'}; \
o = s['shaft_out']; assert len(o['t']) == len(o['damage']) == len(o['damage_rate_per_h']) >= $n_file; \
assert o['t'] == sorted(o['t']) and all(b >= a for a, b in zip(o['damage'], o['damage'][1:])); \
assert o['damage'][$n_file - 1] > 0 and abs(o['damage'][$n_file - 1] - $last_file) <= 1e-9 * $last_file; \
assert d['since'] is None and d['counted_from'] <= o['t'][0]; \
assert o['damage_rate_per_h'][0] is None and o['damage_rate_per_h'][-1] > 0"
# the writer's counters: every row in the file was counted as committed, none refused
req 200 "/api/v1/status"
json "s = d['storage']; assert s['cm_rows'] >= $n_file * 18 and s['cm_dropped'] == 0 and s['cm_queued'] >= 0, s"
req 200 /metrics
grep -q '^torsiond_storage_cm_rows_total [1-9]' "$tmp/body" && grep -q '^torsiond_storage_cm_dropped_total 0$' "$tmp/body" &&
    ok || bad "/metrics lacks the cm row counters: $(grep storage_cm "$tmp/body")"
req 200 "/api/v1/fatigue/history?from=2020-01-01T00:00:00Z&to=now%2B10d&points=3&section=shaft_in" one
req 200 "/api/v1/modes/history?channel=housing_angle_rad&from=2020-01-01T00:00:00Z&to=now%2B10d"
json "o = B('one'); assert [x['name'] for x in o['sections']] == ['shaft_in'] and 1 <= len(o['sections'][0]['t']) <= 3; \
m = d['modes']; assert d['channel'] == 'housing_angle_rad' and [x['mode'] for x in m] == [1, 2]; \
assert abs(m[0]['model_hz'] - 41.1) < 0.5 and abs(m[1]['model_hz'] - 50.7) < 0.5; \
f = [v for v in m[0]['freq_hz'] if v is not None]; assert len(f) >= 3 and all(38 < v < 44 for v in f), f; \
z = [v for v in m[1]['damping_ratio'] if v is not None]; assert z and all(0 < v < 0.1 for v in z), z; \
assert len(m[0]['t']) == len(m[0]['freq_hz']) == len(m[0]['damping_ratio'])"
req 400 "/api/v1/fatigue/history?from=now-1h&to=now&section=nope" e1
err e1 "section: expected one of shaft_in, shaft_out, got 'nope'"
req 400 "/api/v1/modes/history?channel=motor_speed_rpm&from=now-1h&to=now" e2
err e2 "channel: expected shaft_in_torque_Nm, shaft_out_torque_Nm or housing_angle_rad, got 'motor_speed_rpm'"
req 400 "/api/v1/modes/history?from=now-1h&to=now" e3
err e3 "channel: required"
req 400 "/api/v1/fatigue/history?from=now-1h&to=now&points=0" e4
err e4 "points: must be an integer in [1, 10000]"
req 400 "/api/v1/fatigue/history?to=now" e5
err e5 "from: required"
req 400 "/api/v1/fatigue/history?from=now&to=now-1h" e6
err e6 "to: must be greater than from"
req 400 "/api/v1/fatigue/history?from=now-1h&to=now&sections=x" e7
err e7 "sections: unknown parameter"
req 400 "/api/v1/modes/history?channel=housing_angle_rad&from=yesterday&to=now" e8
err e8 "from: "
json "bad = []
for line in open('$tmp/errs'):
    n, want = line.rstrip('\\n').split('\\t')
    m = B(n)['error']['message']
    if not m.startswith(want): bad.append((n, m, want))
assert not bad, bad"

# ---- kill -9: the damage resumes from the newest stored row -----------------------------------
kill -9 "$pid"; wait "$pid" 2>/dev/null; pid=""
stored=$(q "SELECT c.value FROM cm_series c JOIN cm_series_names n ON n.id = c.series
  WHERE n.name = 'fatigue.shaft_out.damage' ORDER BY t DESC LIMIT 1")
n_before=$(rows)
first_t=$(q "SELECT min(t) / 1000.0 FROM cm_series")
start
fatigue || bad "no evaluation after the restart"
cp "$tmp/body" "$tmp/fat.json"
req 200 "/api/v1/status"
json "s = {x['name']: x for x in B('fat')['sections']}; assert s['shaft_out']['damage'] >= $stored > 0, (s['shaft_out']['damage'], $stored); \
e = B('fat'); assert e['since'] is None and abs(e['counted_from'] - $first_t) < 1e-3 and e['counted_from_note'] == ''; \
f = d['fatigue']; assert f['since'] is None and abs(f['counted_from'] - $first_t) < 1e-3 and f['damage_max'] >= $stored"
wait_rows $((n_before + 3)) 10 || bad "no new rows after the restart"
kill -TERM "$pid"; wait "$pid"; pid=""

# ---- fatigue_since inside the records: from the row at or before it -----------------------------
mid_ms=$(q "SELECT t FROM cm_series c JOIN cm_series_names n ON n.id = c.series
  WHERE n.name = 'fatigue.shaft_out.damage' ORDER BY t LIMIT 1 OFFSET 3")
since_s=$((mid_ms / 1000 + 1)) # a whole second just after that row: the row is the newest before it
since=$(date -u -d "@$since_s" +%Y-%m-%dT%H:%M:%SZ)
start "fatigue_since = $since"
fatigue || bad "no evaluation with fatigue_since"
cp "$tmp/body" "$tmp/fat.json"
req 200 "/api/v1/status" st
req 200 "/api/v1/fatigue/history?from=2020-01-01T00:00:00Z&to=now%2B10d&section=shaft_out"
json "e = B('fat'); assert e['since'] == $since_s and abs(e['counted_from'] - $mid_ms / 1000) < 1e-3 and e['counted_from_note'] == ''; \
assert B('st')['fatigue']['since'] == $since_s; \
o = d['sections'][0]; i = [round(t * 1000) for t in o['t']].index($mid_ms); \
assert o['damage'][i] == 0 and all(x < 0 for x in o['damage'][:i]) and o['damage'][-1] > 0; \
assert d['since'] == $since_s"
kill -TERM "$pid"; wait "$pid"; pid=""

# ---- before the records: from the first, with damage consumed before them; in the future: ----
# ---- from the run's start ------------------------------------------------------------------------
before=$(q "SELECT c.value FROM cm_series c JOIN cm_series_names n ON n.id = c.series
  WHERE n.name = 'fatigue.shaft_out.damage' ORDER BY t DESC LIMIT 1")
start "fatigue_since = 2000-01-01T00:00:00Z" "fatigue_initial.shaft_out = 0.5"
fatigue || bad "no evaluation with an early fatigue_since"
json "s = {x['name']: x for x in d['sections']}; assert d['since'] == 946684800 and abs(d['counted_from'] - $first_t) < 1e-3; \
assert 'before the first record' in d['counted_from_note']; \
assert s['shaft_out']['damage'] >= 0.5 + $before and s['shaft_in']['damage'] < 0.5"
grep -q "fatigue_since 2000-01-01T00:00:00Z is before the first record" "$tmp/log" && ok || bad "not logged: $(cat "$tmp/log")"
wait_rows $(($(rows) + 1)) 10 || bad "no row with fatigue_initial"
kill -TERM "$pid"; wait "$pid"; pid=""
# the rows stay the file's own damage: fatigue_initial is not stored
q "SELECT max(value) FROM cm_series c JOIN cm_series_names n ON n.id = c.series
  WHERE n.name = 'fatigue.shaft_out.damage'" | python3 -c "import sys; v = float(sys.stdin.read()); assert $before <= v < 0.5, v" &&
    ok || bad "fatigue_initial went into the stored rows"
newest=$(q "SELECT c.value FROM cm_series c JOIN cm_series_names n ON n.id = c.series
  WHERE n.name = 'fatigue.shaft_out.damage' ORDER BY t DESC LIMIT 1")
newest_t=$(q "SELECT max(t) / 1000.0 FROM cm_series")
start "fatigue_since = 2150-01-01T00:00:00Z"
fatigue || bad "no evaluation with a future fatigue_since"
json "s = {x['name']: x for x in d['sections']}; assert 'in the future' in d['counted_from_note']; \
assert d['counted_from'] >= $newest_t and s['shaft_out']['damage'] < $newest"
kill -TERM "$pid"; wait "$pid"; pid=""

# ---- condition monitoring off: 503 --------------------------------------------------------------
start 'condition_monitoring = false'
req 503 "/api/v1/fatigue/history?from=now-1h&to=now"
req 503 "/api/v1/modes/history?channel=housing_angle_rad&from=now-1h&to=now"
kill -TERM "$pid"; wait "$pid"; pid=""
finish
