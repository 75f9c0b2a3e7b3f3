#!/bin/sh
# CLI tests of `torsion eigen` and `torsion calibrate`: output contracts,
# bad plant files and bad options (exit 2 with a message naming the problem).
set -u
dir=$(dirname "$0")
. "$(dirname "$0")/lib.sh"

# default table: hybrid, elastic, five modes below 200 Hz, 92.248 Hz
expect 0 "" "$T" eigen
grep -q "hybrid model, elastic housing" "$tmp/out" && ok || bad "eigen header"
[ "$(grep -cE '^ +[0-9]+ +[0-9]+\.[0-9]{3} ' "$tmp/out")" -eq 5 ] && ok || bad "eigen: 5 modes expected"
grep -qE '^ +4 +92\.2[45][0-9] ' "$tmp/out" && ok || bad "eigen: mode 4 at 92.248 Hz"

# rigid housing, FEM: 4 modes, 4.883 and 51.420
expect 0 "" "$T" eigen --model fem --housing rigid
grep -qE '^ +1 +4\.88[0-9] ' "$tmp/out" && ok || bad "fem rigid f1"
grep -qE '^ +3 +51\.4[0-9]{2} ' "$tmp/out" && ok || bad "fem rigid f3"
grep -q "215 rod elements" "$tmp/out" && ok || bad "fem: 215 rod elements"

# --json: exactly one object with the documented fields
expect 0 "" "$T" eigen --json
if command -v python3 >/dev/null 2>&1; then
    python3 - "$tmp/out" <<'PY' && ok || bad "eigen --json contract"
import json, sys
o = json.load(open(sys.argv[1]))
assert o["model"] == "hybrid" and o["housing"] == "elastic", o
m = o["modes"]
assert len(m) == 5 and m[0]["frequency_hz"] == 0.0
assert all(a["frequency_hz"] < b["frequency_hz"] for a, b in zip(m, m[1:]))
assert abs(m[4]["frequency_hz"] - 92.248) < 0.09 and abs(m[4]["housing_displacement"]) > 0.5
PY
else
    bad "python3 needed to parse --json output"
fi

# --shapes: header with x_m, kind and one column per mode; shaft and housing rows
expect 0 "" "$T" eigen --housing rigid --shapes "$tmp/s.csv"
head -1 "$tmp/s.csv" | grep -q '^x_m,kind,mode0_0.000Hz,mode1_4.883Hz,mode2_42.000Hz,mode3_51.420Hz$' && ok || bad "shapes header: $(head -1 "$tmp/s.csv")"
[ "$(grep -c ',shaft,' "$tmp/s.csv")" -gt 100 ] && ok || bad "shapes: shaft rows"
[ "$(grep -c ',housing,' "$tmp/s.csv")" -eq 1 ] && ok || bad "shapes: housing row"
awk -F, 'NR > 1 && NF != 6 { exit 1 }' "$tmp/s.csv" && ok || bad "shapes: ragged rows"

# calibrate reproduces the shipped plant
expect 0 "" "$T" calibrate --plant plants/pulverizer.json --write "$tmp/cal.json"
"$T" eigen --plant "$tmp/cal.json" | sed 1d >"$tmp/a" && "$T" eigen | sed 1d >"$tmp/b" && cmp -s "$tmp/a" "$tmp/b" && ok || bad "calibrate: rewritten plant differs"

# bad plant files: exit 2 and the path-qualified rule
while IFS="$(printf '\t')" read -r file msg; do
    [ -n "$file" ] || continue
    expect 2 "$msg" "$T" eigen --plant "$dir/bad_plants/$file"
done <"$dir/bad_plants/EXPECTED"
printf '{"elements": [' >"$tmp/trunc.json"
expect 2 "malformed JSON" "$T" eigen --plant "$tmp/trunc.json"
expect 2 "cannot read" "$T" eigen --plant "$tmp/missing.json"

# FEM, elastic housing: the reference figures
expect 0 "" "$T" eigen --model fem
[ "$(awk '$1 ~ /^[0-9]+$/ { printf "%s ", $2 }' "$tmp/out")" = "0.000 4.506 41.026 50.637 92.248 " ] && ok || bad "fem elastic: $(cat "$tmp/out")"

# badly conditioned plants (tests/cli/stiff_plants: the reference with G x 1e5,
# density x 1e-6, or G x 1e5 and a 1e12 kg m^2 tool): the FEM gives the hybrid
# model's frequencies to the printed digits, or refuses with exit 2 and why
sp="$dir/stiff_plants"
for f in stiff_shafts light_shafts; do
    for h in rigid elastic; do
        expect 0 "" "$T" eigen --plant "$sp/$f.json" --housing "$h"
        awk '$1 ~ /^[0-9]+$/ { print $1, $2 }' "$tmp/out" >"$tmp/hy"
        expect 0 "" "$T" eigen --plant "$sp/$f.json" --housing "$h" --model fem
        awk '$1 ~ /^[0-9]+$/ { print $1, $2 }' "$tmp/out" >"$tmp/fe"
        [ -s "$tmp/hy" ] && cmp -s "$tmp/hy" "$tmp/fe" && ok || bad "fem vs hybrid, $f, $h: $(paste "$tmp/hy" "$tmp/fe" | tr '\n' ' ')"
        grep -qE '^ +0 +0\.000 ' "$tmp/out" && ok || bad "fem, $f, $h: rigid-body mode not at 0 Hz"
    done
done
expect 0 "" "$T" eigen --plant "$sp/stiff_shafts.json" --model fem --json
python3 - "$tmp/out" <<'PY' && ok || bad "fem --json: residual per mode"
import json, sys
m = json.load(open(sys.argv[1]))["modes"]
assert len(m) == 5 and m[0]["frequency_hz"] == 0.0 and m[0]["residual"] == 0.0, m
assert all(0 < x["residual"] < 1e-6 for x in m[1:]), m
PY
expect 2 "fem: eigenpairs inaccurate (strain coordinates: residual" "$T" eigen --plant "$sp/heavy_tool_stiff_shafts.json" --model fem
grep -q "nodal coordinates: residual .*too badly conditioned for the FEM model; use the hybrid model" "$tmp/err" && ok || bad "fem refusal: $(cat "$tmp/err")"
[ ! -s "$tmp/out" ] && ok || bad "fem refusal printed a table"
expect 0 "" "$T" eigen --plant "$sp/heavy_tool_stiff_shafts.json"

# --operating nominal on badly conditioned plants: the FEM linearisation used
# to print an empty table with exit 0 (its 444-state matrix had ||A|| = 8e17);
# now both models print the same coupled modes, or refuse with exit 2 and why
for f in stiff_shafts light_shafts; do
    for h in rigid elastic; do
        expect 0 "" "$T" eigen --operating nominal --plant "$sp/$f.json" --housing "$h" --damping-c 1125
        awk '$1 ~ /^[0-9]+$/ { print $1, $2, $3, $4 }' "$tmp/out" >"$tmp/hy"
        expect 0 "" "$T" eigen --operating nominal --plant "$sp/$f.json" --housing "$h" --damping-c 1125 --model fem
        awk '$1 ~ /^[0-9]+$/ { print $1, $2, $3, $4 }' "$tmp/out" >"$tmp/fe"
        [ "$(wc -l <"$tmp/fe")" -ge 6 ] && cmp -s "$tmp/hy" "$tmp/fe" && ok || bad "operating fem vs hybrid, $f, $h: $(paste "$tmp/hy" "$tmp/fe" | tr '\n' ' ')"
    done
done
expect 0 "" "$T" eigen --operating nominal --plant "$sp/stiff_shafts.json" --model fem --json
python3 - "$tmp/out" <<'PY' && ok || bad "operating fem --json: checked figures per mode"
import json, sys
o = json.load(open(sys.argv[1]))
m = o["modes"]
assert o["states"] == 14 and o["basis_hz"] == 10000, o
assert [round(x["frequency_hz"], 3) for x in m] == [0.0, 2.136, 15.842, 41.204, 48.756, 50.761, 92.281], m
assert all(x["residual"] < 1e-10 and x["error_bound"] < 1e-10 and x["truncation"] == 0 for x in m), m
PY
expect 2 "linearisation: the FEM modes up to 10000 Hz are refused: fem: eigenpairs inaccurate" "$T" eigen --operating nominal --plant "$sp/heavy_tool_stiff_shafts.json" --model fem
[ ! -s "$tmp/out" ] && ok || bad "operating fem refusal printed a table"
expect 2 "linearisation: real eigenvalue -6.4" "$T" eigen --operating nominal --plant "$sp/heavy_tool_stiff_shafts.json"
grep -q "inaccurate at working precision: relative residual .*too badly conditioned for the linearisation" "$tmp/err" && ok || bad "operating hybrid refusal: $(cat "$tmp/err")"
# the reference drive: FEM and hybrid agree to the printed digits
expect 0 "" "$T" eigen --operating nominal --damping-c 1125
sed 1d "$tmp/out" >"$tmp/hy"
expect 0 "" "$T" eigen --operating nominal --damping-c 1125 --model fem
sed 1d "$tmp/out" | cmp -s "$tmp/hy" - && ok || bad "operating reference fem vs hybrid"
grep -qE '^ +3 +2\.148 +0\.2175 ' "$tmp/out" && ok || bad "operating reference mode 3: $(cat "$tmp/out")"
# c = 625: the damper's overdamped housing pair at 165.6 Hz (zeta 0.996) misses the
# truncation limit next to an exceptional point; it is kept and flagged (*, converged
# false), the resonant modes are converged (docs/model.md section 3); was exit 2
expect 0 "" "$T" eigen --operating nominal --damping-c 625
grep -qE '^ +8 +165\.566 +0\.9962 .*  \*$' "$tmp/out" && ok || bad "c = 625: flagged row: $(cat "$tmp/out")"
[ "$(grep -c '\*$' "$tmp/out")" -eq 1 ] && grep -q '^\* not converged in the modal basis' "$tmp/out" && ok || bad "c = 625: one flagged row and the footnote"
for model in hybrid fem; do
    expect 0 "" "$T" eigen --operating nominal --damping-c 625 --model $model --json
    python3 - "$tmp/out" <<'PY' && ok || bad "c = 625 --json ($model): converged flags"
import json, sys
o = json.load(open(sys.argv[1]))
m = o["modes"]
assert o["unconverged"] == 1 and o["truncation_limit"] == 1e-4, o
bad = [x for x in m if not x["converged"]]
assert len(bad) == 1 and abs(bad[0]["frequency_hz"] - 165.5) < 0.2 and bad[0]["truncation"] > 1e-4, bad
assert bad[0]["damping_ratio"] > 0.99, bad
ok = [x for x in m if x["converged"]]
assert all(x["truncation"] <= 1e-4 for x in ok), ok
assert [round(x["frequency_hz"], 3) for x in ok if x["frequency_hz"] > 1] == [2.125, 15.917, 42.096, 48.754, 51.449], ok
PY
done

# hybrid model on shafts too stiff for its root search: refused, the FEM solves
# them (G x 1e10: the hybrid model printed 4.508 Hz for 4.520 before)
python3 - "$tmp/g10.json" <<'PY'
import json, sys
p = json.load(open("plants/pulverizer.json"))
for e in p["elements"]:
    if e["type"] == "shaft":
        e["G"] *= 1e10
json.dump(p, open(sys.argv[1], "w"))
PY
expect 2 "hybrid: mode 1 at 4.51 Hz not resolved at working precision" "$T" eigen --plant "$tmp/g10.json"
grep -q "too stiff (or the mode too close to 0 Hz) for the hybrid model, use the FEM model" "$tmp/err" && ok || bad "hybrid refusal: $(cat "$tmp/err")"
expect 0 "" "$T" eigen --plant "$tmp/g10.json" --model fem
[ "$(awk '$1 ~ /^[0-9]+$/ { printf "%s ", $2 }' "$tmp/out")" = "0.000 4.520 41.110 50.707 92.286 " ] && ok || bad "fem G x 1e10: $(cat "$tmp/out")"
# G x 1e15: the root search used to end in "iteration did not converge", and
# G x 1e30 printed the rigid-body mode alone
sed 's/"G":\t80770000000,/"G":\t8.077e25,/' plants/pulverizer.json >"$tmp/g15.json"
expect 2 "hybrid: modes below 200 Hz not resolved at working precision: rounding of the shafts' stiffness is" "$T" eigen --plant "$tmp/g15.json" --housing rigid
expect 0 "" "$T" eigen --plant "$tmp/g15.json" --housing rigid --model fem
[ "$(awk '$1 ~ /^[0-9]+$/ { printf "%s ", $2 }' "$tmp/out")" = "0.000 4.901 42.088 51.503 " ] && ok || bad "fem G x 1e15: $(cat "$tmp/out")"

# bad options
expect 2 "--model: expected hybrid or fem, got 'modal'" "$T" eigen --model modal
expect 2 "--housing: expected rigid or elastic" "$T" eigen --housing floating
expect 2 "--fmax: must be > 0" "$T" eigen --fmax -5
expect 2 "--fmax: expected a number, got 'abc'" "$T" eigen --fmax abc
expect 2 "unknown option '--fmx'" "$T" eigen --fmx 3
expect 2 "needs a value" "$T" eigen --plant
expect 2 "unknown command 'eigne'" "$T" eigne
expect 2 "--f2: must be > 0" "$T" calibrate --f2 0
expect 0 "" "$T" eigen --help
expect 1 "cannot write" "$T" eigen --shapes /nonexistent/dir/x.csv

# --operating nominal: the linearised electromechanical modes
expect 0 "" "$T" eigen --operating nominal --json
python3 - "$tmp/out" <<'PY' && ok || bad "eigen --operating --json contract"
import json, sys
o = json.load(open(sys.argv[1]))
assert o["operating"] == "nominal" and abs(o["speed_rpm"] - 1465) < 1
m = [x for x in o["modes"] if x["frequency_hz"] > 0]
assert all("damping_ratio" in x and "housing_participation" in x for x in o["modes"])
assert 1.0 < m[0]["frequency_hz"] < 4.883 and 0.05 < m[0]["damping_ratio"] < 0.5, m[0]
PY
expect 0 "" "$T" eigen --operating nominal --damping-c 1125
grep -q "c = 1125 N s/m" "$tmp/out" && ok || bad "eigen --operating header"
expect 2 "--operating: expected nominal" "$T" eigen --operating idle
expect 2 "--damping-c: must be in [c_min, c_max]" "$T" eigen --operating nominal --damping-c 1e6
expect 2 "--damping-c needs --operating" "$T" eigen --damping-c 100

finish
