#!/bin/sh
# Condition monitoring against the real daemon (docs/operations.md, "Condition
# monitoring"): bad keys refused naming them; GET /api/v1/fatigue lists the
# plant's sections with finite, non-negative figures; GET /api/v1/spectrum
# gives a density whose integral is positive, the model's modes (41.1 and
# 50.7 Hz among them) and the tracked modes found near them; bad parameters
# are 400s naming the parameter; status.fatigue and the /metrics families;
# in resonance (load k = 0.425, damping off) the damage rate rises by more
# than six orders of magnitude and fatigue_rate_high raises; with
# condition_monitoring = false the routes answer 503 and status.fatigue is null.
set -u
. "$(dirname "$0")/lib.sh"
D=${TORSIOND:-build/torsiond}
SPEED=10
printf 'ops rw-secret-token-cm rw\n' >"$tmp/tokens"
chmod 600 "$tmp/tokens"
RW="Authorization: Bearer rw-secret-token-cm"
pid=""
cleanup() { [ -n "$pid" ] && kill "$pid" 2>/dev/null && wait "$pid" 2>/dev/null; rm -rf "$tmp"; }
trap cleanup EXIT
req() { # req EXPECTED_STATUS METHOD PATH [curl args...]: body in $tmp/body
    want=$1 m=$2 p=$3; shift 3
    got=$(curl -s -m 10 -o "$tmp/body" -w '%{http_code}' -X "$m" "$base$p" "$@")
    if [ "$got" = "$want" ]; then ok; else bad "$m $p -> $got, want $want: $(head -c 300 "$tmp/body")"; fi
}
json() { python3 -c "import json,sys,math; d=json.load(open('$tmp/body')); $1" && ok || bad "json check failed: $1 on $(head -c 600 "$tmp/body")"; }
# the frame time of the last evaluation, from GET /api/v1/fatigue
fatigue_t() { curl -s -m 5 "$base/api/v1/fatigue" | python3 -c "import json,sys; print(json.load(sys.stdin)['t'] or 0)" 2>/dev/null || echo 0; }
# waits (at most $2 s) until the evaluations' frame time has passed $1
wait_frame_t() {
    end=$(($(date +%s) + $2))
    while [ "$(date +%s)" -lt "$end" ]; do
        python3 -c "import sys; sys.exit(0 if float('$(fatigue_t)') >= $1 else 1)" && return 0
        sleep 0.5
    done
    return 1
}

# ---- configuration --------------------------------------------------------------------------
conf() { printf '%s\n' "$@" >"$tmp/c.conf"; }
conf 'spectrum_segment = 1000'
expect 2 "spectrum_segment: must be a power of two in [256, 65536], got 1000" \
    "$D" --config "$tmp/c.conf" --check-config
conf 'spectrum_window_s = 0.5'
expect 2 "spectrum_window_s: must be in [1, 3600], got 0.5" "$D" --config "$tmp/c.conf" --check-config
conf 'condition_monitoring = maybe'
expect 2 "condition_monitoring: expected true or false, got 'maybe'" "$D" --config "$tmp/c.conf" --check-config
conf 'alarm.x = quantity=fatigue_rate threshold=1e-20 unit=pct'
expect 2 "alarm.x: unit: fatigue_rate is in per_h, got 'pct'" "$D" --config "$tmp/c.conf" --check-config

# ---- the daemon: damping off, nominal load --------------------------------------------------
conf 'spectrum_window_s = 60' 'spectrum_segment = 4096'
"$D" --config "$tmp/c.conf" --port 0 --db "$tmp/t.db" --token-file "$tmp/tokens" --damping off \
    --speed $SPEED 2>"$tmp/log" &
pid=$!
if ! wait_ready "$tmp/log"; then
    bad "daemon did not become ready: $not_ready"
    finish
    exit 1
fi
req 200 GET /api/v1/fatigue
t0=$(python3 -c "import json; print(json.load(open('$tmp/body'))['t'] or 0)")
[ "$t0" = 0 ] && t0=$(date +%s)
# the start-up (about 2 s) out of the rate's 60 s window: 65 s of frame time
wait_frame_t "$t0 + 65" 60 || bad "the evaluations did not reach 65 s of frame time"
req 200 GET /api/v1/fatigue
json "s = {x['name']: x for x in d['sections']}; assert set(s) == {'shaft_in', 'shaft_out'}, s; \
assert s['shaft_in']['channel'] == 'shaft_in_torque_Nm' and s['shaft_out']['channel'] == 'shaft_out_torque_Nm'; \
assert all(x['material'] == '42CrMo4+QT' for x in s.values()); \
assert all(math.isfinite(x['damage']) and x['damage'] >= 0 and x['damage_closed'] <= x['damage'] for x in s.values()); \
assert all(x['cycles'] > 0 and x['max_amplitude_Pa'] > 0 for x in s.values()); \
assert all(x['damage_rate_per_h'] is not None and x['damage_rate_per_h'] >= 0 for x in s.values()); \
assert d['rate_window_s'] == 60 and d['damage_rate_max_per_h'] == max(x['damage_rate_per_h'] for x in s.values())"
nominal=$(python3 -c "import json; print(json.load(open('$tmp/body'))['damage_rate_max_per_h'])")

req 200 GET "/api/v1/spectrum?channel=housing_angle_rad&fmax=100"
json "assert d['channel'] == 'housing_angle_rad' and d['unit'] == 'rad' and d['segment'] == 4096; \
assert abs(d['df_hz'] - 1000 / 4096) < 1e-12 and d['window_s'] == 60 and d['segments'] >= 20; \
assert len(d['f']) == len(d['psd']) == int(100 / d['df_hz']) + 1 and d['f'][-1] <= 100; \
assert all(p >= 0 for p in d['psd']) and sum(d['psd']) * d['df_hz'] > 0; \
fm = [m['freq_hz'] for m in d['model_modes']]; \
assert any(abs(f - 41.12) < 0.05 for f in fm) and any(abs(f - 50.69) < 0.05 for f in fm), fm; \
t = d['tracked']; assert [x['mode'] for x in t] == [1, 2]; \
assert abs(t[0]['model_hz'] - 41.12) < 0.05 and abs(t[1]['model_hz'] - 50.69) < 0.05; \
assert all(x['found'] and abs(x['drift_pct']) < 5 and x['why'] == '' for x in t), t; \
i = max(range(len(d['psd'])), key=lambda k: d['psd'][k] if 35 <= d['f'][k] <= 45 else -1); \
assert abs(d['f'][i] - t[0]['peak_hz']) <= 2 * d['df_hz'], (d['f'][i], t[0])"
req 200 GET "/api/v1/spectrum?channel=shaft_out_torque_Nm"
json "assert d['unit'] == 'N m' and d['psd_unit'] == '(N m)^2/Hz' and len(d['psd']) == 2049 and sum(d['psd']) > 0"

# bad parameters: 400 naming them
req 400 GET "/api/v1/spectrum"
json "assert 'channel: required' in d['error']['message']"
req 400 GET "/api/v1/spectrum?channel=motor_speed_rpm"
json "m = d['error']['message']; assert m.startswith('channel: expected') and 'motor_speed_rpm' in m, m"
req 400 GET "/api/v1/spectrum?channel=housing_angle_rad&fmax=-1"
json "assert d['error']['message'].startswith('fmax:')"
req 400 GET "/api/v1/spectrum?channel=housing_angle_rad&fmax=abc"
json "assert d['error']['message'].startswith('fmax:')"
req 400 GET "/api/v1/spectrum?channel=housing_angle_rad&colour=red"
json "assert 'colour: unknown parameter' in d['error']['message']"
req 400 GET "/api/v1/fatigue?section=x"
req 405 POST /api/v1/fatigue -H "$RW"

req 200 GET /api/v1/status
json "f = d['fatigue']; assert f['damage_max_section'] in ('shaft_in', 'shaft_out') and f['damage_max'] >= 0; \
assert f['damage_rate_max_per_h'] >= 0 and f['mode_drift_max_pct'] >= 0"
req 200 GET /metrics
for l in 'torsiond_fatigue_damage{section="shaft_in"} ' 'torsiond_fatigue_damage{section="shaft_out"} ' \
    'torsiond_fatigue_damage_rate_per_hour{section="shaft_out"} ' 'torsiond_mode_frequency_hz{mode="1"} ' \
    'torsiond_mode_drift_pct{mode="2"} ' 'torsiond_alarm_active{alarm="fatigue_rate_high",severity="warning"} 0'; do
    grep -qF "$l" "$tmp/body" && ok || bad "/metrics lacks '$l'"
done
req 200 GET /api/v1/alarms
json "a = {x['id']: x for x in d['alarms']}; assert a['fatigue_rate_high']['state'] == 'normal' and a['mode_drift']['state'] == 'normal', (a['fatigue_rate_high'], a['mode_drift'])"

# ---- resonance: the damage rate rises by orders of magnitude --------------------------------
t1=$(fatigue_t)
req 202 POST /api/v1/scenario -H "$RW" -H 'Content-Type: application/json' -d '{"load":{"k":0.425}}'
# the 60 s window full of resonance, and fatigue_rate_high's 90 s on-delay passed
wait_frame_t "$t1 + 100" 60 || bad "the evaluations did not reach 40 s of resonance"
req 200 GET /api/v1/fatigue
json "r = d['damage_rate_max_per_h']; assert r > 1e6 * $nominal and r > 1e-26, (r, $nominal)"
printf 'nominal rate %s /h, resonance %s /h\n' "$nominal" \
    "$(python3 -c "import json; print(json.load(open('$tmp/body'))['damage_rate_max_per_h'])")"
req 200 GET /api/v1/alarms
json "a = {x['id']: x for x in d['alarms']}['fatigue_rate_high']; assert a['state'] == 'active_unacked', a"
kill "$pid" && wait "$pid"
pid=""

# ---- off -----------------------------------------------------------------------------------
conf 'condition_monitoring = false'
"$D" --config "$tmp/c.conf" --port 0 --db "$tmp/off.db" --speed $SPEED 2>"$tmp/log" &
pid=$!
if wait_ready "$tmp/log"; then
    req 503 GET /api/v1/fatigue
    json "assert 'condition_monitoring = false' in d['error']['message']"
    req 503 GET "/api/v1/spectrum?channel=housing_angle_rad"
    req 200 GET /api/v1/status
    json "assert d['fatigue'] is None"
    req 200 GET /metrics
    grep -q '^torsiond_fatigue_damage' "$tmp/body" && bad "/metrics has fatigue with condition_monitoring = false" || ok
else
    bad "daemon (off) did not become ready: $not_ready"
fi
finish
