#!/bin/sh
# CLI tests of `torsion design`: the front table and its picks, the JSON and
# CSV contracts (every point with feasibility and the pareto flag), a stroke
# limit that marks points infeasible, and bad input (exit 2 naming it).
# Coarse grids keep it to a few seconds.
set -u
. "$(dirname "$0")/lib.sh"

# the paper's K0 and a soft one, three c each, no refinement: 6 points
expect 0 "" "$T" design --k0 1000:7900:2 --c 0:1000:3 --no-refine
grep -q '^6 points (constant law), 6 feasible, ' "$tmp/out" && ok || bad "design summary: $(sed -n 2p "$tmp/out")"
grep -qE '^constant +7900 +92\.2[45] ' "$tmp/out" && ok || bad "design: K0 7900 row with f_h 92.25 Hz"
grep -qE '^constant +1000 +58\.6[0-9] ' "$tmp/out" && ok || bad "design: K0 1000 row with f_h 58.7 Hz"
grep -q '^nearest to the paper' "$tmp/out" && ok || bad "design: no nearest-to-paper line"
grep -qE '^best feasible resonant: constant K0 = 1000 .*c = 0 N s/m: resonant 67\.[0-9] %' "$tmp/out" && ok || bad "design: best resonant pick: $(grep '^best feasible resonant' "$tmp/out")"
grep -q '^least stroke with >= 41 % resonant: constant K0 = 1000 ' "$tmp/out" && ok || bad "design: 41 % pick"
# rows are sorted by stroke
awk '$NF ~ /^front/ {print $(NF-2)}' "$tmp/out" >"$tmp/strokes"
[ -s "$tmp/strokes" ] && sort -n -c "$tmp/strokes" 2>/dev/null && ok || bad "design: front rows not sorted by stroke"

# JSON: every point, inputs, pareto flags that agree with the front count; the
# refined optimum at the paper's K0 is optimize's 8.1 %
expect 0 "" "$T" design --k0 7900:7900:1 --c 0:5000:3 --refine-scan 5 --json
if command -v python3 >/dev/null 2>&1; then
    python3 - "$tmp/out" <<'PY' && ok || bad "design --json contract"
import json, sys
o = json.load(open(sys.argv[1]))
i = o["inputs"]
assert i["k0"] == {"lo": 7900, "hi": 7900, "n": 1, "spacing": "log"}, i
assert i["c"]["n"] == 3 and i["refine"] is True and i["refine_scan"] == 5
assert i["max_housing_angle_rad"] is None
pts = o["points"]
assert len(pts) == 5, len(pts)                      # 3 grid points + 2 refined
assert sum(p["pareto"] for p in pts) == o["front"] > 0
assert all(p["feasible"] and p["infeasible"] == [] for p in pts)
best = max(p["reduction_resonant"] for p in pts)
assert abs(best - 0.081) < 0.002, best
for p in pts:
    assert abs(p["stroke_mm"] - 430 * p["housing_angle_rad"]) < 1e-6 * p["stroke_mm"]
    assert abs(p["f_housing_hz"] - 92.248) < 0.1
PY
else
    bad "python3 needed to parse --json output"
fi

# the semi-active law with --refine-epsilon: per K0 and c_base two more points, the epsilon
# within the range that minimises J of each case, no worse than any grid point
expect 0 "" "$T" design --law semi-active --k0 3967:3967:1 --c-base 400:400:1 --epsilon 0.5:8:5 \
    --refine-epsilon --refine-scan 5 --json
python3 - "$tmp/out" <<'PY' && ok || bad "design --refine-epsilon --json"
import json, sys
o = json.load(open(sys.argv[1]))
i = o["inputs"]
assert i["refine_epsilon"] is True and i["refine"] is False and i["refine_scan"] == 5, i
pts = o["points"]
assert len(pts) == 7, len(pts)                      # 5 grid points + 2 refined
grid, ref = pts[:5], pts[5:]
assert all(abs(p["epsilon"] - e) < 1e-9 for p, e in zip(grid, (0.5, 1, 2, 4, 8))), grid
for p, key in zip(ref, ("reduction_resonant", "reduction_startup")):
    assert p["law"] == "semi-active" and p["c_base_Nspm"] == 400 and 0.5 <= p["epsilon"] <= 8, p
    assert p[key] >= max(g[key] for g in grid) - 1e-9, (key, p[key], [g[key] for g in grid])
PY
# at the paper's K0 the resonant optimum is the epsilon torsion optimize finds (3.947,
# docs/validation.md): 8.5 % below passive
expect 0 "" "$T" design --law semi-active --k0 7900:7900:1 --epsilon 0.5:8:5 --refine-epsilon --json
python3 -c "
import json; p = json.load(open('$tmp/out'))['points'][5]
assert abs(p['epsilon'] / 3.947 - 1) < 0.01 and abs(p['reduction_resonant'] - 0.085) < 0.001, p" && ok ||
    bad "design --refine-epsilon at K0 = 7900: $(head -c 300 "$tmp/out")"
expect 0 "" "$T" design --law semi-active --k0 3967:3967:1 --c-base 400:400:1 --epsilon 0.5:8:3 --refine-epsilon
grep -q '^5 points (semi-active law, optimal epsilon per K0, c_base and case added), ' "$tmp/out" && ok ||
    bad "design --refine-epsilon summary: $(grep points "$tmp/out")"
expect 2 "--refine-epsilon: applies to the semi-active law" "$T" design --refine-epsilon
expect 2 "--refine-epsilon: needs an --epsilon range LO:HI:N with LO < HI" "$T" design --law semi-active \
    --epsilon 2:2:1 --refine-epsilon
expect 2 "--refine-scan: there is no refinement to scan for" "$T" design --law semi-active --refine-scan 5

# a stroke limit: points above it are kept, marked infeasible, off the front
expect 0 "" "$T" design --k0 1000:7900:2 --c 100:1000:2 --no-refine --max-stroke-mm 100 --json --csv "$tmp/d.csv"
python3 - "$tmp/out" "$tmp/d.csv" <<'PY' && ok || bad "design stroke limit"
import csv, json, sys
o = json.load(open(sys.argv[1]))
pts = o["points"]
assert len(pts) == 4
assert abs(o["inputs"]["max_housing_angle_rad"] - 0.1 / 0.43) < 1e-9
for p in pts:
    over = p["stroke_mm"] > 100
    assert p["feasible"] == (not over), p
    assert (p["infeasible"] == ["housing angle above the limit"]) == over
    assert not (over and p["pareto"])
assert any(not p["feasible"] for p in pts) and any(p["feasible"] for p in pts)
rows = list(csv.DictReader(open(sys.argv[2])))
assert len(rows) == 4 and [int(r["feasible"]) for r in rows] == [int(p["feasible"]) for p in pts]
PY
# every point infeasible: the picks say so
expect 0 "" "$T" design --k0 7900:7900:1 --c 0:1000:2 --no-refine --max-housing-angle 0.01
grep -q ', 0 feasible, 0 on the front' "$tmp/out" && ok || bad "design: all infeasible summary"
grep -q '^nearest to the paper.*: none among the feasible points' "$tmp/out" && ok || bad "design: no pick"
# a c grid beyond --c-max: reported infeasible, not run
expect 0 "" "$T" design --k0 7900:7900:1 --c 0:2000:2 --no-refine --c-max 1500 --all
grep -qE '^constant +7900 .* 2000\.0 .*infeasible:c$' "$tmp/out" && ok || bad "design: c above c-max row: $(cat "$tmp/out")"
grep -E '^constant ' "$tmp/out" | tail -1 | grep -q 'infeasible:c$' && ok || bad "design --all: the point not run is listed last"

# the semi-active law
expect 0 "" "$T" design --law semi-active --k0 7900:7900:1 --epsilon 3.947:3.947:1 --json
python3 -c '
import json, sys
p = json.load(open(sys.argv[1]))["points"]
assert len(p) == 1 and p[0]["law"] == "semi-active" and p[0]["epsilon"] == 3.947
assert abs(p[0]["reduction_resonant"] - 0.085) < 0.005 and p[0]["c_base_Nspm"] == 1125
' "$tmp/out" && ok || bad "design semi-active point"

# bad input
expect 2 "--k0: expected LO:HI:N" "$T" design --k0 1000:7900
expect 2 "--k0: N must be in [1, 200], got 0" "$T" design --k0 1000:7900:0
expect 2 "--k0: LO must be > 0" "$T" design --k0 0:7900:3
expect 2 "--k0: LO must be > 0" "$T" design --k0 -5:7900:3
expect 2 "--c: need LO < HI" "$T" design --c 500:100:3
expect 2 "--c: need LO < HI (or LO = HI with N = 1)" "$T" design --c 100:500:1
expect 2 "--c: LO must be >= 0" "$T" design --c -100:500:3
expect 2 "--epsilon: LO must be > 0" "$T" design --law both --epsilon 0:5:3
expect 2 "--epsilon: applies to the semi-active law" "$T" design --epsilon 1:5:3
expect 2 "--c: applies to the constant law" "$T" design --law semi-active --c 0:100:3
expect 2 "--no-refine: applies to the constant law" "$T" design --law semi-active --no-refine
expect 2 "--epsilon: expected LO:HI:N" "$T" design --law both --epsilon 1:5:x
expect 2 "--law: expected constant, semi-active or both" "$T" design --law pid
expect 2 "--model: expected hybrid or fem" "$T" design --model modal
expect 2 "--max-stroke-mm: must be > 0" "$T" design --max-stroke-mm 0
expect 2 "--max-housing-angle" "$T" design --max-housing-angle abc
expect 2 "--c-max: must be > c_min" "$T" design --c-max 0
expect 2 "--refine-scan: must be a whole number in [3, 64]" "$T" design --refine-scan 2
expect 2 "more than 20000" "$T" design --k0 1000:7900:200 --c 0:5000:200
expect 2 "unknown option" "$T" design --frobnicate
python3 - "$(dirname "$0")/../../plants/pulverizer.json" "$tmp/nomotor.json" <<'PY'
import json, sys
p = json.load(open(sys.argv[1]))
del p["motor"]
json.dump(p, open(sys.argv[2], "w"))
PY
expect 2 "needs a gear with housing actuators" "$T" design --plant "$tmp/nomotor.json"
expect 2 "--csv" "$T" design --k0 7900:7900:1 --c 0:1000:2 --no-refine --csv "$tmp/no/such/dir.csv"
expect 0 "" "$T" design --help
grep -q -- '--max-stroke-mm' "$tmp/out" && ok || bad "design --help lists --max-stroke-mm"

finish
