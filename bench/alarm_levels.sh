#!/bin/sh
# The shaft-torque figures the default alarm thresholds are set against
# (docs/operations.md, "Alarms"): torsiond with damping off, first the
# nominal (non-resonant, k = 1) load, then the resonant one (k = 0.425), and
# with semi-active damping on that resonance. Prints, per case, the 1 s
# windows' peak-to-peak and RMS torque of both shafts per M_n (status
# shaft_torque_1s), min / median / max over the windows after a settling
# time, and the 1 s windows' largest |housing angle| (the current value of
# the housing_angle_high alarm in GET /api/v1/alarms).
# Usage: bench/alarm_levels.sh [SECONDS_PER_CASE] (default 20).
# Needs build/torsiond, curl, python3. Loopback only; stops what it starts.
set -u
D=${TORSIOND:-build/torsiond}
secs=${1:-20}
tmp=$(mktemp -d)
pid=""
cleanup() { [ -n "$pid" ] && kill "$pid" 2>/dev/null && wait "$pid" 2>/dev/null; rm -rf "$tmp"; }
trap cleanup EXIT
printf 'bench rw-secret-bench-token rw\n' >"$tmp/tokens" && chmod 600 "$tmp/tokens"
"$D" --port 0 --db "$tmp/t.db" --token-file "$tmp/tokens" --damping off 2>"$tmp/log" &
pid=$!
port=""
for _ in $(seq 200); do
    port=$(sed -n 's|.*listening on http://127.0.0.1:\([0-9]*\)/.*|\1|p' "$tmp/log" | head -1)
    [ -n "$port" ] && break
    sleep 0.05
done
[ -n "$port" ] || { echo "torsiond did not start: $(tail -3 "$tmp/log")" >&2; exit 1; }
base="http://127.0.0.1:$port"
auth="Authorization: Bearer rw-secret-bench-token"

# samples the status once a second for $secs seconds into $tmp/$1
sample() {
    : >"$tmp/$1"
    : >"$tmp/$1.alarms"
    for _ in $(seq "$secs"); do
        curl -s "$base/api/v1/status" >>"$tmp/$1" && echo >>"$tmp/$1"
        curl -s "$base/api/v1/alarms" >>"$tmp/$1.alarms" && echo >>"$tmp/$1.alarms"
        sleep 1
    done
}
summary() {
    python3 - "$tmp/$1" "$2" <<'PY'
import json, sys, statistics
rows = [json.loads(l)["shaft_torque_1s"] for l in open(sys.argv[1]) if l.strip()]
rows = rows[5:]  # settled
print(sys.argv[2])
for k in ("input_pp_per_Mn", "output_pp_per_Mn", "input_rms_per_Mn", "output_rms_per_Mn"):
    v = sorted(r[k] for r in rows)
    print("  %-18s min %6.2f  median %6.2f  max %6.2f  (%d windows)" % (k, v[0], statistics.median(v), v[-1], len(v)))
h = []
for l in list(open(sys.argv[1] + ".alarms"))[5:]:
    if l.strip():
        a = [x for x in json.loads(l)["alarms"] if x["quantity"] == "housing_angle"]
        if a and a[0]["current"] is not None:
            h.append(a[0]["current"])
if h:
    h.sort()
    print("  %-18s min %6.3f  median %6.3f  max %6.3f  rad" % ("housing_peak", h[0], statistics.median(h), h[-1]))
PY
}
sleep 3 # start-up from standstill takes about 1 s
sample nominal
curl -s -o /dev/null -X POST -H "$auth" -d '{"load":{"k":0.425}}' "$base/api/v1/scenario"
sample resonance
curl -s -o /dev/null -X PUT -H "$auth" -d '{"damping_mode":"semi-active"}' "$base/api/v1/setpoints"
sample damped
summary nominal "damping off, k = 1 (nominal load)"
summary resonance "damping off, k = 0.425 (resonance)"
summary damped "semi-active damping, k = 0.425"
