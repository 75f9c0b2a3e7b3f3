#!/bin/sh
# CLI tests of torsion optimize, sensitivity and validate: output contracts,
# exit statuses, bad input.
set -u
. "$(dirname "$0")/lib.sh"

# validate --fast: the eigen rows, all passing; --json contract
expect 0 "" "$T" validate --fast
grep -q "^4 passed, 0 failed" "$tmp/out" && ok || bad "validate --fast: $(tail -1 "$tmp/out")"
expect 0 "" "$T" validate --fast --json
python3 - "$tmp/out" <<'PY' && ok || bad "validate --json contract"
import json, sys
o = json.load(open(sys.argv[1]))
rows = o["rows"]
assert len(rows) == 4 and o["failed"] == 0
for r in rows:
    assert set(r) >= {"figure", "paper", "ours", "error", "tolerance", "pass"}
    assert r["pass"] is True and abs(r["error"]) <= r["tolerance"]
PY
# shafts too stiff for the hybrid model (G x 1e10): its reason, exit 2 (was exit 1, silent)
python3 - "$tmp/g10.json" <<'PY'
import json, sys
p = json.load(open("plants/pulverizer.json"))
for e in p["elements"]:
    if e["type"] == "shaft":
        e["G"] *= 1e10
json.dump(p, open(sys.argv[1], "w"))
PY
expect 2 "torsion validate: rigid housing: hybrid: mode 1 at 4.94 Hz not resolved at working precision" "$T" validate --fast --plant "$tmp/g10.json"
grep -q "use the FEM model" "$tmp/err" && ok || bad "validate, stiff shafts: $(cat "$tmp/err")"
[ ! -s "$tmp/out" ] && ok || bad "validate, stiff shafts: printed $(head -c 200 "$tmp/out")"
# the full table: 11 rows; the exit status says whether all passed
"$T" validate --json >"$tmp/full" 2>"$tmp/err"; st=$?
python3 - "$tmp/full" "$st" <<'PY' && ok || bad "validate (full) rows and exit status"
import json, sys
o = json.load(open(sys.argv[1])); st = int(sys.argv[2])
assert len(o["rows"]) == 11
assert o["failed"] == sum(not r["pass"] for r in o["rows"])
assert (st == 0) == (o["failed"] == 0)
PY

# optimize: finds an interior optimum of constant damping near the paper's 1125 N s/m
expect 0 "" "$T" optimize --scenario resonant --json
python3 - "$tmp/out" <<'PY' && ok || bad "optimize resonant"
import json, sys
r = json.load(open(sys.argv[1]))["results"][0]
assert r["scenario"] == "resonant" and 500 < r["optimum"] < 2500, r
assert r["criterion"] < r["criterion_passive"] and r["runs"] > 10
PY
expect 0 "" "$T" optimize --param epsilon --scenario startup
grep -q "startup (k = 1" "$tmp/out" && ok || bad "optimize epsilon output"
expect 2 "--param: expected c or epsilon" "$T" optimize --param k
expect 2 "--scenario: expected resonant, startup or both" "$T" optimize --scenario idle
expect 2 "--lo/--hi" "$T" optimize --lo 3000 --hi 100
expect 2 "--scan must be" "$T" optimize --scan 2

# sensitivity: six rows, JSON fields
expect 0 "" "$T" sensitivity --json
python3 - "$tmp/out" <<'PY' && ok || bad "sensitivity --json"
import json, sys
rows = json.load(open(sys.argv[1]))["rows"]
assert len(rows) == 6
assert all({"dpp_in", "dpp_out", "step_check_in", "step_check_out"} <= set(r) for r in rows)
# start-up: more constant damping, larger start-up transient
s = [r for r in rows if r["scenario"] == "startup" and r["parameter"].startswith("c (")][0]
assert s["dpp_in"] > 0 and s["step_check_in"] < 0.2, s
PY
expect 2 "--step: must be in" "$T" sensitivity --step 0
expect 2 "must stay in [c_min, c_max]" "$T" sensitivity --c 4900

finish
