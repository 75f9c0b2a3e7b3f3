#!/bin/sh
# The mode-shift alarm on live data (docs/spectrum.md §6): a rig-mode torsiond
# fed by `torsion replay` as fast as it goes. The reference drive's data (damping
# off) gives a baseline and no mode_shift alarm; then data of a drive whose
# coupling_3 is 10 % softer moves the tracked 41 Hz mode by what
# `torsion eigen --operating nominal --json` predicts for the two plants (within
# one bin) and raises mode_shift, while mode_drift (against the model, 12 %)
# stays quiet; POST /api/v1/modes/baseline (rw) relearns on the new drive and the
# shift returns to about 0; a restart on the same file takes the stored baseline
# back. A second daemon fed the reference drive under
# semi-active control learns its own baseline and stays quiet. GET
# /api/v1/spectrum?window= averages the newest segments and refuses a window
# outside its limits; bad keys are refused naming them.
set -u
. "$(dirname "$0")/lib.sh"
D=${TORSIOND:-build/torsiond}
PY=$(python3 -c 'import sys; print(sys.executable)')
printf 'ops rw-tok-drift-0001 rw\ndaq daq-tok-drift-0001 ingest\n' >"$tmp/tokens"
chmod 600 "$tmp/tokens"
RW="Authorization: Bearer rw-tok-drift-0001"
pid=""
cleanup() { [ -n "$pid" ] && kill "$pid" 2>/dev/null && wait "$pid" 2>/dev/null; rm -rf "$tmp"; }
trap cleanup EXIT
req() { # req EXPECTED_STATUS METHOD PATH [curl args...]: body in $tmp/body
    want=$1 m=$2 p=$3; shift 3
    got=$(curl -s -m 10 -o "$tmp/body" -w '%{http_code}' -X "$m" "$base$p" "$@")
    if [ "$got" = "$want" ]; then ok; else bad "$m $p -> $got, want $want: $(head -c 300 "$tmp/body")"; fi
}
json() { $PY -c "import json,sys,math; d=json.load(open('$tmp/body')); $1" && ok || bad "json check failed: $1 on $(head -c 900 "$tmp/body")"; }
conf() { printf '%s\n' "$@" >"$tmp/c.conf"; }

# ---- configuration --------------------------------------------------------------------------
conf 'mode_baseline_s = -1'
expect 2 "mode_baseline_s: must be in [0, 86400] s (0: learned on request only), got -1" \
    "$D" --config "$tmp/c.conf" --check-config
conf 'mode_baseline_s = 1e6'
expect 2 "mode_baseline_s: must be in [0, 86400]" "$D" --config "$tmp/c.conf" --check-config
conf 'alarm.x = quantity=mode_shift_pct threshold=1 unit=per_h'
expect 2 "alarm.x: unit: mode_shift_pct is in pct, got 'per_h'" "$D" --config "$tmp/c.conf" --check-config

# ---- the data: 200 s of the stochastic load, the start-up (2 s) left out --------------------
"$PY" -c "import json; p=json.load(open('plants/pulverizer.json'))
[e for e in p['elements'] if e['name']=='coupling_3'][0]['stiffness']*=0.9
json.dump(p,open('$tmp/soft3.json','w'),indent=1)"
sim() { # sim OUT [simulate args...]
    out=$1; shift
    "$T" simulate --load stochastic --duration 200 "$@" --out "$tmp/full.csv" 2>/dev/null &&
        awk -F, 'NR == 1 || $1 >= 2' "$tmp/full.csv" >"$tmp/$out" && ok || bad "torsion simulate $*"
}
sim ref.csv --seed 1
sim soft.csv --seed 2 --plant "$tmp/soft3.json"
sim soft2.csv --seed 4 --plant "$tmp/soft3.json"
sim semi.csv --seed 3 --damping semi-active
# the model's mode 1 of each plant (the one near 41 Hz)
mode1() { "$T" eigen --operating nominal --json "$@" | "$PY" -c "import json,sys
print(min((m['frequency_hz'] for m in json.load(sys.stdin)['modes']), key=lambda f: abs(f - 41.1)))"; }
e_ref=$(mode1)
e_soft=$(mode1 --plant "$tmp/soft3.json")

# ---- a rig-mode daemon, baseline over 20 s, the spectrum's default 60 s window --------------
conf 'source = rig' 'mode_baseline_s = 20'
start() {
    "$D" --config "$tmp/c.conf" --port 0 --db "$tmp/$1.db" --token-file "$tmp/tokens" 2>"$tmp/$1.log" &
    pid=$!
    wait_ready "$tmp/$1.log" || { bad "daemon did not become ready: $not_ready"; finish; exit 1; }
}
t0=$(($(date +%s) - 3000)) # the replays are stamped in the past, one after the other
replay() { # replay FILE: all of it at once, then until the evaluations reach its end (10 s)
    rows=$(($(wc -l <"$tmp/$1") - 1))
    timeout 60 "$T" replay "$tmp/$1" --to "$base/api/v1/ingest" --no-pace \
        --channels housing_angle_rad,shaft_in_torque_Nm,shaft_out_torque_Nm --t0 "$t0" \
        --token-file "$tmp/tokens" --token-name daq >/dev/null 2>"$tmp/replay.err" && ok ||
        bad "replay $1: $(tail -2 "$tmp/replay.err")"
    end=$((t0 + rows / 1000 - 2))
    t0=$((t0 + rows / 1000 + 1))
    for _ in $(seq 100); do
        t=$(curl -s -m 5 "$base/api/v1/spectrum?channel=housing_angle_rad&fmax=1" |
            "$PY" -c "import json,sys; print(int(json.load(sys.stdin)['t'] or 0))" 2>/dev/null || echo 0)
        [ "$t" -ge "$end" ] && return 0
        sleep 0.1
    done
    bad "replay $1: the evaluations did not reach $end (at $t)"
}
spectrum() { req 200 GET "/api/v1/spectrum?channel=housing_angle_rad&fmax=100"; }
alarm_state() { # alarm_state ID: prints its state
    curl -s -m 5 "$base/api/v1/alarms" | "$PY" -c "import json,sys
print({a['id']: a['state'] for a in json.load(sys.stdin)['alarms']}['$1'])"
}

start ref
req 503 GET "/api/v1/spectrum?channel=housing_angle_rad&window=10"
req 401 POST /api/v1/modes/baseline
replay ref.csv
spectrum
# the baseline is the reference drive's; its shift is scatter (docs/spectrum.md §6: < 1 %)
json "b = d['baseline']; m = d['tracked'][0]; assert not b['learning'] and b['t'] > 0, b; \
assert m['found'] and abs(m['baseline_hz'] - $e_ref) < 0.5 and abs(m['shift_pct']) < 1.0, m; \
assert abs(m['freq_hz'] - $e_ref) < 0.5 and abs(m['drift_pct'] - 100 * (m['freq_hz'] - m['model_hz']) / m['model_hz']) < 1e-6, m"
base_hz=$("$PY" -c "import json; print(json.load(open('$tmp/body'))['tracked'][0]['baseline_hz'])")
[ "$(alarm_state mode_shift)" = normal ] && ok || bad "mode_shift after the reference: $(alarm_state mode_shift)"
# the window: the newest k = round(2 W fs / N) - 1 segments
req 200 GET "/api/v1/spectrum?channel=housing_angle_rad&fmax=100&window=10"
json "assert d['segments'] == 4 and abs(d['window_s'] - 10.24) < 1e-9 and d['segments_full'] == 28, d['segments']; \
assert len(d['psd']) == len(d['f']) and all(p >= 0 for p in d['psd'])"
req 200 GET "/api/v1/spectrum?channel=housing_angle_rad&fmax=100&window=60"
json "assert d['segments'] == 28 and abs(d['window_s'] - 59.392) < 1e-9"
req 400 GET "/api/v1/spectrum?channel=housing_angle_rad&window=61"
json "assert d['error']['message'] == 'window: must be in [4.096, 60] s (one 4096-sample segment to the configured spectrum_window_s), got 61', d"
req 400 GET "/api/v1/spectrum?channel=housing_angle_rad&window=2"
json "assert 'window: must be in [4.096, 60] s' in d['error']['message'] and d['error']['message'].endswith('got 2')"
req 400 GET "/api/v1/spectrum?channel=housing_angle_rad&window=abc"
json "assert d['error']['message'] == \"window: must be a number of seconds > 0, got 'abc'\""
req 400 GET "/api/v1/spectrum?channel=housing_angle_rad&window=-1"

# ---- coupling_3 10 % softer: the shift eigen predicts, the alarm -----------------------------
replay soft.csv
spectrum
json "m = d['tracked'][0]; assert m['found'] and m['baseline_hz'] == $base_hz, m; \
moved, want = m['freq_hz'] - m['baseline_hz'], $e_soft - $e_ref; \
assert abs(moved - want) <= d['df_hz'], (moved, want, d['df_hz']); \
assert m['shift_pct'] < -1.5 and abs(m['drift_pct']) < 12, m; \
print('test_mode_drift: coupling_3 -10 %%: mode 1 moved %+.3f Hz (eigen %+.3f Hz), shift %+.2f %%, drift from the model %+.2f %%' % (moved, want, m['shift_pct'], m['drift_pct']))"
[ "$(alarm_state mode_shift)" = active_unacked ] && ok || bad "mode_shift after the softened drive: $(alarm_state mode_shift)"
[ "$(alarm_state mode_drift)" = normal ] && ok || bad "mode_drift after the softened drive: $(alarm_state mode_drift)"
req 200 GET /metrics
json_metrics() { "$PY" -c "import re; t=open('$tmp/body').read(); $1" && ok || bad "metrics: $1: $(grep torsiond_mode "$tmp/body")"; }
json_metrics "v = float(re.search(r'^torsiond_mode_shift_pct\{mode=\"1\"\} (\S+)$', t, re.M).group(1)); assert v < -1.5, v; \
assert abs(float(re.search(r'^torsiond_mode_baseline_hz\{mode=\"1\"\} (\S+)$', t, re.M).group(1)) - $base_hz) < 1e-6; \
assert 'torsiond_alarm_active{alarm=\"mode_shift\",severity=\"warning\"} 1' in t"
req 200 GET /api/v1/status
json "f = d['fatigue']; assert f['mode_shift_max_pct'] > 1.5 and f['mode_drift_max_pct'] < 12, f"

# ---- the operator relearns on the new drive ---------------------------------------------------
req 400 POST /api/v1/modes/baseline -H "$RW" -d '{"freq_hz": 41}'
json "assert d['error']['message'].startswith('body: expected nothing or {}')"
req 200 POST /api/v1/modes/baseline -H "$RW"
json "assert d['learning'] is True"
# audited: who asked, and the baseline it replaced (Hz per mode, the housing angle's)
req 200 GET "/api/v1/audit?limit=1000"
json "a = [r for r in d['audit'] if r['field'] == 'modes.baseline']; assert len(a) == 1, d; r = a[0]; \
assert r['token'] == 'ops' and r['new'] == 'relearn' and isinstance(r['old'], list) and abs(r['old'][0] - $e_ref) < 0.5, r"
replay soft2.csv
spectrum
json "m = d['tracked'][0]; b = d['baseline']; assert not b['learning'], b; \
assert abs(m['baseline_hz'] - $e_soft) < 0.5 and abs(m['shift_pct']) < 1.0, m"
state=$(alarm_state mode_shift)
[ "$state" = cleared_unacked ] && ok || bad "mode_shift after relearning: $state, want cleared_unacked"
grep -q "the tracked modes' baseline is relearned (asked by ops from 127.0.0.1)" "$tmp/ref.log" && ok ||
    bad "no log line for the relearning: $(grep cm "$tmp/ref.log" | tail -3)"
[ "$(grep -c "the tracked modes' baseline is fixed and stored" "$tmp/ref.log")" = 2 ] && ok ||
    bad "want two 'fixed and stored' lines: $(grep cm: "$tmp/ref.log" | tail -3)"
soft_hz=$("$PY" -c "import json; print(json.load(open('$tmp/body'))['tracked'][0]['baseline_hz'])")
kill "$pid" && wait "$pid"
pid=""

# ---- a restart on the same file takes the stored baseline ----------------------------------------
mv "$tmp/ref.log" "$tmp/ref1.log"
start ref
grep -q "the tracked modes' baseline from the file: mode 1 at" "$tmp/ref.log" && ok ||
    bad "no 'baseline from the file' line: $(head -20 "$tmp/ref.log")"
req 200 GET /metrics
json_metrics "assert abs(float(re.search(r'^torsiond_mode_baseline_hz\{mode=\"1\"\} (\S+)$', t, re.M).group(1)) - $soft_hz) < 1e-6"
replay soft.csv
spectrum
json "m = d['tracked'][0]; assert not d['baseline']['learning'] and abs(m['baseline_hz'] - $soft_hz) < 1e-9 and abs(m['shift_pct']) < 1.0, (d['baseline'], m)"
# a change of the damping relearns (it moves the modes); one of nothing does not
req 200 PUT /api/v1/setpoints -H "$RW" -d '{"damping_mode": "constant", "damping_Nspm": 1000}'
grep -q "the damping changed (semi-active to constant): the tracked modes' baseline is relearned" "$tmp/ref.log" && ok ||
    bad "no relearning at the damping change: $(grep cm: "$tmp/ref.log" | tail -3)"
replay soft2.csv
spectrum
json "assert d['baseline']['learning'] is False and d['tracked'][0]['baseline_hz'] != $soft_hz, d['tracked'][0]"
kill "$pid" && wait "$pid"
pid=""

# ---- semi-active control: its own baseline, no alarm -------------------------------------------
start semi
replay semi.csv
spectrum
json "m = d['tracked'][0]; assert not d['baseline']['learning'] and m['found'] and abs(m['shift_pct']) < 1.5, m; \
print('test_mode_drift: semi-active: mode 1 at %.3f Hz, baseline %.3f Hz, drift from the c_min model %+.2f %%' % (m['freq_hz'], m['baseline_hz'], m['drift_pct']))"
[ "$(alarm_state mode_shift)" = normal ] && ok || bad "mode_shift under semi-active control: $(alarm_state mode_shift)"
finish
