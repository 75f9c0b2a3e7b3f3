#!/bin/sh
# CLI tests of `torsion fatigue`: a simulated start-up and a resonant run
# through the whole chain (rainflow, Goodman, S-N, Miner), the ASTM E1049-85
# sequence end to end, invariance to --chunk, Kt's effect against the S-N
# slope, and bad input (exit 2 with a message naming the problem).
set -u
. "$(dirname "$0")/lib.sh"

if ! command -v python3 >/dev/null 2>&1; then
    bad "python3 needed to read --json output"
    finish
    exit 1
fi

# start-up from standstill (3 s) and the steady state at k = 1 and k = 0.425
expect 0 "" "$T" simulate --duration 3 --out "$tmp/start.csv"
expect 0 "" "$T" simulate --duration 6 --out "$tmp/nom.csv"
expect 0 "" "$T" simulate --duration 6 --k 0.425 --out "$tmp/res.csv"

# the table: a header line, the column names, one row per section
expect 0 "" "$T" fatigue "$tmp/start.csv"
grep -q '3001 rows, t = 0.000 .. 3.000 s (3.000 s); gate 1 MPa' "$tmp/out" && ok || bad "table header: $(head -1 "$tmp/out")"
grep -qE '^shaft_in +shaft_in +55\.00 +0\.00 +1\.00 +42CrMo4\+QT ' "$tmp/out" && ok || bad "table: shaft_in row: $(cat "$tmp/out")"
grep -qE '^shaft_out +shaft_out +70\.00 +0\.00 +1\.00 +42CrMo4\+QT ' "$tmp/out" && ok || bad "table: shaft_out row"

# --json: the documented fields, rate and life consistent with the damage
expect 0 "" "$T" fatigue "$tmp/start.csv" --json
cp "$tmp/out" "$tmp/start.json"
python3 - "$tmp/start.json" <<'PY' && ok || bad "fatigue --json contract (start-up)"
import json, sys
o = json.load(open(sys.argv[1]))
assert o["rows"] == 3001 and abs(o["duration_s"] - 3) < 1e-9 and o["gate_Pa"] == 1e6, o
s = {x["name"]: x for x in o["sections"]}
assert list(s) == ["shaft_in", "shaft_out"], s.keys()
for x, d in (("shaft_in", 0.055), ("shaft_out", 0.070)):
    a = s[x]
    assert a["torque"] == x and abs(a["outer_diameter_m"] - d) < 1e-12 and a["Kt"] == 1, a
    assert a["material"]["name"] == "42CrMo4+QT" and a["material"]["below_endurance_limit"] == "haibach"
    assert a["samples"] == 3001 and a["cycles"] > 10 and a["damage"] > 0, a
    assert 0 < a["damage_closed"] <= a["damage"]
    assert a["cycles_damaging"] == 0  # far below the endurance limit (docs/fatigue.md)
    rate = a["damage"] / (3 / 3600)
    assert abs(a["damage_per_hour"] / rate - 1) < 1e-12 and abs(a["life_hours"] * rate - 1) < 1e-12, a
# the output shaft carries kappa = 4.25 times the torque on a section 1.27 x wider:
# its stresses are higher (4.25 / 1.27^3 = 2.07 x)
assert 1.9 < s["shaft_out"]["max_range_Pa"] / s["shaft_in"]["max_range_Pa"] < 2.3
PY

# resonance (k = 0.425) against nominal (k = 1), steady state after 2 s:
# the damage rate on both shafts is many orders of magnitude higher
expect 0 "" "$T" fatigue "$tmp/nom.csv" --from 2 --json
cp "$tmp/out" "$tmp/nom.json"
expect 0 "" "$T" fatigue "$tmp/res.csv" --from 2 --json
cp "$tmp/out" "$tmp/res.json"
python3 - "$tmp/nom.json" "$tmp/res.json" <<'PY' && ok || bad "resonance damage vs nominal"
import json, sys
nom, res = (json.load(open(p)) for p in sys.argv[1:3])
assert nom["rows"] == 4001 and abs(nom["t0"] - 2) < 1e-9, nom
for i in range(2):
    n, r = nom["sections"][i], res["sections"][i]
    assert r["max_amplitude_Pa"] > 4 * n["max_amplitude_Pa"], (n, r)
    assert r["damage_per_hour"] > 1e10 * n["damage_per_hour"] > 0, (n["damage_per_hour"], r["damage_per_hour"])
PY

# the same cycles however the file is cut into batches: byte-identical output
for c in 1 7 1000 100000; do
    expect 0 "" "$T" fatigue "$tmp/res.csv" --from 2 --json --chunk $c
    cmp -s "$tmp/out" "$tmp/res.json" && ok || bad "--chunk $c changes the result"
done
expect 0 "" "$T" fatigue "$tmp/start.csv" --json --chunk 3
cmp -s "$tmp/out" "$tmp/start.json" && ok || bad "--chunk 3 changes the start-up result"

# ASTM E1049-85's example through the CLI: torques -2, 1, -3, 5, -1, 3, -4, 4, -2 kN m
# on the 55 mm input section count 4 cycles in all (0.5 + 0.5 + 1 + 0.5 + 3 x 0.5),
# the largest of range 9 kN m: sqrt(3) 16 T / (pi d^3) = 53.02 kPa per N m
printf 't,shaft_in_torque_Nm,shaft_out_torque_Nm\n' >"$tmp/astm.csv"
i=0
for v in -2000 1000 -3000 5000 -1000 3000 -4000 4000 -2000; do
    printf '%s,%s,\n' "$i" "$v" >>"$tmp/astm.csv"; i=$((i + 1))
done
expect 0 "" "$T" fatigue "$tmp/astm.csv" --json
python3 - "$tmp/out" <<'PY' && ok || bad "ASTM sequence through the CLI"
import json, math, sys
o = json.load(open(sys.argv[1]))
a, b = o["sections"]
assert a["cycles"] == 4 and a["samples"] == 9, a
k = math.sqrt(3) * 16 / (math.pi * 0.055 ** 3)
assert abs(a["max_range_Pa"] / (9000 * k) - 1) < 1e-12, a["max_range_Pa"]
assert b["samples"] == 0 and b["cycles"] == 0 and b["damage"] == 0, b  # empty cells: no samples
assert abs(o["duration_s"] - 8) < 1e-12
PY

# Kt = 2 on the output section: every cycle stays below S_e, on Haibach's
# slope 2k - 1 = 17.48 (k = 1 / 0.1082), so the damage grows by 2^17.48 and a
# little more through Goodman's mean-stress term
cat >"$tmp/kt.json" <<'EOF'
{"sections": [{"name": "plain", "torque": "shaft_out"},
              {"name": "fillet", "torque": "shaft_out", "Kt": 2}]}
EOF
python3 - "$tmp/kt.json" plants/pulverizer.json "$tmp/kt_plant.json" <<'PY' || bad "kt plant"
import json, sys
extra, base = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
base.update(extra)
json.dump(base, open(sys.argv[3], "w"))
PY
expect 0 "" "$T" fatigue "$tmp/res.csv" --from 2 --json --plant "$tmp/kt_plant.json"
python3 - "$tmp/out" "$tmp/res.json" <<'PY' && ok || bad "Kt = 2: damage against the S-N slope"
import json, sys
o, ref = (json.load(open(p)) for p in sys.argv[1:3])
plain, fillet = o["sections"]
assert plain["damage"] == ref["sections"][1]["damage"]  # the default section's twin
r = fillet["damage"] / plain["damage"]
slope = 2 / 0.1082 - 1
assert 2 ** slope < r < 1.5 * 2 ** slope, r
assert fillet["cycles"] == plain["cycles"] and fillet["cycles_damaging"] == 0
PY

# bad input: exit 2 with a message naming the problem
expect 2 "no FILE.csv" "$T" fatigue
expect 2 "cannot read" "$T" fatigue "$tmp/missing.csv"
: >"$tmp/empty.csv"
expect 2 "empty (expected a header" "$T" fatigue "$tmp/empty.csv"
printf 't,shaft_in_torque_Nm\n0,1\n' >"$tmp/noout.csv"
expect 2 'no column shaft_out_torque_Nm in the header (section "shaft_out" sees it)' "$T" fatigue "$tmp/noout.csv"
printf 'time,shaft_in_torque_Nm,shaft_out_torque_Nm\n0,1,2\n' >"$tmp/not.csv"
expect 2 "line 1: no column t in the header" "$T" fatigue "$tmp/not.csv"
printf 't,shaft_in_torque_Nm,shaft_out_torque_Nm\n0,1,2\n0.001,abc,2\n' >"$tmp/word.csv"
expect 2 "line 3: shaft_in_torque_Nm: not a finite number: 'abc'" "$T" fatigue "$tmp/word.csv"
printf 't,shaft_in_torque_Nm,shaft_out_torque_Nm\n0,1,nan\n' >"$tmp/nan.csv"
expect 2 "line 2: shaft_out_torque_Nm: not a finite number: 'nan'" "$T" fatigue "$tmp/nan.csv"
printf 't,shaft_in_torque_Nm,shaft_out_torque_Nm\n1,1,2\n0.5,1,2\n' >"$tmp/back.csv"
expect 2 "line 3: t = 0.5 goes back" "$T" fatigue "$tmp/back.csv"
printf 't,shaft_in_torque_Nm,shaft_out_torque_Nm\n0,1\n' >"$tmp/short.csv"
expect 2 "line 2: 2 cells, the header has 3" "$T" fatigue "$tmp/short.csv"
printf 't,shaft_in_torque_Nm,shaft_out_torque_Nm\n,1,2\n' >"$tmp/not.csv"
expect 2 "line 2: t is empty" "$T" fatigue "$tmp/not.csv"
printf 't,shaft_in_torque_Nm,shaft_out_torque_Nm\n' >"$tmp/hdr.csv"
expect 2 "no data rows" "$T" fatigue "$tmp/hdr.csv"
expect 2 "no data rows at or after --from" "$T" fatigue "$tmp/start.csv" --from 10
expect 2 "--chunk: must be a whole number of rows in [1, 1e7], got 0" "$T" fatigue "$tmp/start.csv" --chunk 0
expect 2 "--chunk: must be a whole number of rows in [1, 1e7], got 2.5" "$T" fatigue "$tmp/start.csv" --chunk 2.5
expect 2 "--gate: must be >= 0 Pa, got -1" "$T" fatigue "$tmp/start.csv" --gate -1
expect 2 "unknown option '--kt'" "$T" fatigue "$tmp/start.csv" --kt 2
printf '{"sections": [{"name": "x", "torque": "shaft_in", "Kt": 0.5}]}' >"$tmp/badkt.json"
python3 - "$tmp/badkt.json" plants/pulverizer.json "$tmp/badkt_plant.json" <<'PY' || bad "badkt plant"
import json, sys
extra, base = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
base.update(extra)
json.dump(base, open(sys.argv[3], "w"))
PY
expect 2 "sections[0].Kt: must be >= 1, got 0.5" "$T" fatigue "$tmp/start.csv" --plant "$tmp/badkt_plant.json"
python3 -c "
import json, sys
p = json.load(open('plants/pulverizer.json')); p['sections'] = []
json.dump(p, open(sys.argv[1], 'w'))" "$tmp/nosec.json"
expect 2 "the plant has no sections" "$T" fatigue "$tmp/start.csv" --plant "$tmp/nosec.json"
expect 0 "" "$T" fatigue --help
grep -q "usage: torsion fatigue FILE.csv" "$tmp/out" && ok || bad "fatigue --help"

finish
