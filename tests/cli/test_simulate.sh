#!/bin/sh
# CLI tests of `torsion simulate`: the CSV contract (header, rows, decimation),
# the stderr summary, damping and load options, reproducible stochastic load,
# and bad input (exit 2 with a message naming the option; exit 1 on I/O).
set -u
. "$(dirname "$0")/lib.sh"

# csv FILE CHECK...: python3 assertions on the parsed CSV (rows: dicts of floats)
csv() {
    f=$1; shift
    python3 - "$f" "$@" <<'PY'
import csv, sys
rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(open(sys.argv[1]))]
for check in sys.argv[2:]:
    assert eval(check), check
PY
}

if ! command -v python3 >/dev/null 2>&1; then
    echo "python3 needed (scripts/deps.sh installs it)"; echo "0 passed, 1 failed"; exit 1
fi

header='t,motor_speed_rpm,tool_speed_rpm,drive_speed_rpm,motor_torque_Nm,load_torque_Nm,shaft_in_torque_Nm,shaft_out_torque_Nm,housing_angle_rad,housing_torque_Nm,damping_Nspm,stator_current_A'

# header, 51 rows at 100 Hz over 0.5 s, t from 0 to 0.5, summary on stderr
expect 0 "real-time factor" "$T" simulate --duration 0.5 --rate 100
cp "$tmp/out" "$tmp/r100.csv"
[ "$(head -1 "$tmp/r100.csv")" = "$header" ] && ok || bad "header: $(head -1 "$tmp/r100.csv")"
[ "$(sed 1d "$tmp/r100.csv" | wc -l)" -eq 51 ] && ok || bad "--rate 100: $(sed 1d "$tmp/r100.csv" | wc -l) rows, want 51"
csv "$tmp/r100.csv" 'rows[0]["t"] == 0' 'abs(rows[-1]["t"] - 0.5) < 1e-9' \
    'all(abs(b["t"] - a["t"] - 0.01) < 1e-9 for a, b in zip(rows, rows[1:]))' \
    'all(len(r) == 12 for r in rows)' && ok || bad "--rate 100: t column"
[ "$(wc -l <"$tmp/err")" -eq 1 ] && ok || bad "summary is not one line: $(cat "$tmp/err")"

# decimation: the 100 Hz rows are every 10th row of the default 1000 Hz output
expect 0 "" "$T" simulate --duration 0.5
[ "$(sed 1d "$tmp/out" | wc -l)" -eq 501 ] && ok || bad "default rate: $(sed 1d "$tmp/out" | wc -l) rows, want 501"
sed 1d "$tmp/out" | awk 'NR % 10 == 1' >"$tmp/dec"
sed 1d "$tmp/r100.csv" | cmp -s - "$tmp/dec" && ok || bad "--rate 100 rows differ from every 10th 1 kHz row"

# --out writes the file, nothing on stdout
expect 0 "real-time factor" "$T" simulate --duration 0.2 --out "$tmp/o.csv"
[ ! -s "$tmp/out" ] && [ "$(head -1 "$tmp/o.csv")" = "$header" ] && ok || bad "--out"

# damping: constant:1125 holds 1125 N s/m (the fluid starts at the command); off is c_min = 0
expect 0 "" "$T" simulate --duration 0.3 --rate 100 --damping constant:1125
grep -q ',1125\.00,[^,]*$' "$tmp/out" && ok || bad "constant:1125: damping column not printed as 1125.00"
csv "$tmp/out" 'all(r["damping_Nspm"] == 1125 for r in rows if r["t"] > 0.1)' && ok || bad "constant:1125 after 0.1 s"
expect 0 "" "$T" simulate --duration 0.3 --rate 100 --damping off
csv "$tmp/out" 'all(r["damping_Nspm"] == 0 for r in rows)' && ok || bad "--damping off: not 0"

# stochastic load: reproducible from the seed, different for another seed
expect 0 "" "$T" simulate --duration 1.5 --rate 200 --load stochastic --seed 7
cp "$tmp/out" "$tmp/s7a.csv"
expect 0 "" "$T" simulate --duration 1.5 --rate 200 --load stochastic --seed 7
cmp -s "$tmp/out" "$tmp/s7a.csv" && ok || bad "--seed 7: two runs differ"
expect 0 "" "$T" simulate --duration 1.5 --rate 200 --load stochastic --seed 8
cmp -s "$tmp/out" "$tmp/s7a.csv" && bad "--seed 8 gives the same CSV as --seed 7" || ok
expect 0 "" "$T" simulate --duration 1.5 --rate 200
cmp -s "$tmp/out" "$tmp/s7a.csv" && bad "stochastic load equals the square load" || ok

# FEM model runs and speeds up the drive like the hybrid one
expect 0 "fem model" "$T" simulate --model fem --duration 1.5 --rate 100
csv "$tmp/out" 'len(rows) == 151' 'rows[-1]["motor_speed_rpm"] > 1300' && ok || bad "--model fem output"

# bad input: exit 2, the message names the option
expect 2 "--model: expected hybrid or fem, got 'x'" "$T" simulate --model x
expect 2 "--housing: expected rigid or elastic" "$T" simulate --housing x
expect 2 "--k: must be in" "$T" simulate --k 0
expect 2 "--duration: must be at least one step" "$T" simulate --duration 0.001 --dt 0.01
expect 0 "not a whole number of steps" "$T" simulate --duration 0.01 --rate 300
expect 2 "--k: must be in" "$T" simulate --k -1
expect 2 "--a: must be in" "$T" simulate --a -1
expect 2 "--dt: must be in" "$T" simulate --dt 0
expect 2 "--duration: must be in" "$T" simulate --duration -1
expect 2 "--rate: must be in" "$T" simulate --rate 0
expect 2 "--load: expected square or stochastic, got 'triangle'" "$T" simulate --load triangle
expect 2 "--damping: constant:C needs C in" "$T" simulate --damping constant:abc
expect 2 "--damping: constant:C needs C in" "$T" simulate --damping constant:99999
expect 2 "--damping: expected off, constant:C or semi-active, got 'sometimes'" "$T" simulate --damping sometimes
expect 0 "semi-active damping" "$T" simulate --damping semi-active --k 0.425 --duration 1 --rate 100
python3 - "$tmp/out" <<'PY' && ok || bad "semi-active: damping within [c_min, c_max] and varying"
import csv, sys
c = [float(r["damping_Nspm"]) for r in csv.DictReader(open(sys.argv[1]))]
assert all(0 <= x <= 5000 for x in c) and max(c) - min(c) > 1, (min(c), max(c))
PY
expect 2 "--epsilon and --c-base need --damping semi-active" "$T" simulate --epsilon 2
expect 2 "epsilon: must be in" "$T" simulate --damping semi-active --epsilon -1
expect 2 "--seed: must be a whole number" "$T" simulate --seed 1.5
expect 2 "unknown option '--speed'" "$T" simulate --speed 3
python3 - plants/pulverizer.json "$tmp/nomotor.json" <<'PY' && ok || bad "cannot make a plant without motor"
import json, sys
p = json.load(open(sys.argv[1]))
del p["motor"]
json.dump(p, open(sys.argv[2], "w"))
PY
expect 2 'no "motor"' "$T" simulate --plant "$tmp/nomotor.json" --duration 0.1
expect 1 "cannot write" "$T" simulate --duration 0.1 --out /nonexistent/x.csv
expect 0 "" "$T" simulate --help
grep -q -- "--damping" "$tmp/out" && ok || bad "--help lacks --damping"

# shafts too stiff for the hybrid model (G x 1e10): its reason, exit 2; the FEM runs them
python3 - "$tmp/g10.json" <<'PY'
import json, sys
p = json.load(open("plants/pulverizer.json"))
for e in p["elements"]:
    if e["type"] == "shaft":
        e["G"] *= 1e10
json.dump(p, open(sys.argv[1], "w"))
PY
expect 2 "torsion simulate: hybrid: mode 1 at 4.51 Hz not resolved at working precision" "$T" simulate --plant "$tmp/g10.json" --duration 0.01 --out "$tmp/g10.csv"
grep -q "use the FEM model" "$tmp/err" && ! grep -q "value out of range" "$tmp/err" && ok || bad "simulate, stiff shafts: $(cat "$tmp/err")"
expect 0 "" "$T" simulate --plant "$tmp/g10.json" --model fem --duration 0.01 --out "$tmp/g10.csv"

finish
