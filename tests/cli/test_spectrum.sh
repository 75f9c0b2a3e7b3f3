#!/bin/sh
# CLI tests of `torsion spectrum`: the issue's coupling-softening test done
# offline (the reference drive and one whose coupling_3 is 10 % softer, both
# under the stochastic load; the tracked frequency of the mode that coupling
# governs moves by what `torsion eigen --operating nominal` predicts, within
# one frequency bin), the output contracts, and bad input (exit 2, a message).
set -u
. "$(dirname "$0")/lib.sh"

if ! command -v python3 >/dev/null 2>&1; then
    bad "python3 needed to build the plant and parse --json output"
    finish
    exit
fi

# the softened plant: coupling_3 (elements[9]) at 90 % of its stiffness
python3 - plants/pulverizer.json "$tmp/soft.json" <<'PY'
import json, sys
p = json.load(open(sys.argv[1]))
c = [e for e in p["elements"] if e["name"] == "coupling_3"][0]
c["stiffness"] *= 0.9
json.dump(p, open(sys.argv[2], "w"))
PY

# 120 s of the stochastic load (random levels held over half a tool turn):
# about 56 segments of 4096 samples at 1 kHz after the 2 s start-up
for pl in ref:plants/pulverizer.json soft:$tmp/soft.json; do
    name=${pl%%:*} file=${pl#*:}
    expect 0 "" "$T" simulate --plant "$file" --load stochastic --seed 1 --duration 120 --out "$tmp/$name.csv"
    expect 0 "" "$T" spectrum "$tmp/$name.csv" --channel shaft_out_torque_Nm --skip 2 --plant "$file" --json
    cp "$tmp/out" "$tmp/$name.spec.json"
    expect 0 "" "$T" eigen --plant "$file" --operating nominal --json
    cp "$tmp/out" "$tmp/$name.eigen.json"
done

python3 - "$tmp" <<'PY' && ok || bad "coupling softening: tracked shift against the model's"
import json, sys
d = sys.argv[1]
spec = {n: json.load(open(f"{d}/{n}.spec.json")) for n in ("ref", "soft")}
eig = {n: json.load(open(f"{d}/{n}.eigen.json")) for n in ("ref", "soft")}
df = spec["ref"]["df_hz"]
assert abs(df - 1000 / 4096) < 1e-12 and spec["ref"]["segments"] == 56, spec["ref"]["segments"]

def near(modes, f):
    return min((m["frequency_hz"] for m in modes), key=lambda g: abs(g - f))

moved = []
for k in range(2):
    r, s = spec["ref"]["modes"][k], spec["soft"]["modes"][k]
    assert r["found"] and s["found"], (r, s)
    # the model's frequencies beside the tracked ones are eigen --operating nominal's
    fr, fs = near(eig["ref"]["modes"], r["model_hz"]), near(eig["soft"]["modes"], s["model_hz"])
    assert abs(fr - r["model_hz"]) < 1e-9 and abs(fs - s["model_hz"]) < 1e-9, (fr, fs)
    # each tracked mode within 1 % of the model
    for m in (r, s):
        assert abs(m["shift_rel"]) < 0.01, m
    predicted, measured = fs - fr, s["frequency_hz"] - r["frequency_hz"]
    # the shift within one bin (0.244 Hz) of the prediction
    assert abs(measured - predicted) < df, (k, predicted, measured)
    moved.append((abs(predicted), k, predicted, measured))
# coupling_3 governs the 41 Hz mode: it moves by -1.30 Hz (5 bins), the 51 Hz one by -0.34
big = max(moved)
assert big[1] == 0 and big[2] < -4 * df and big[3] < -4 * df, moved
print("coupling_3 -10 %%: predicted %.3f Hz, tracked %.3f Hz" % (big[2], big[3]))
PY

# the table: header, one row a bin up to --fmax, and the modes beside the model's
expect 0 "" "$T" spectrum "$tmp/ref.csv" --channel shaft_out_torque_Nm --skip 2 --fmax 100 --plant plants/pulverizer.json
grep -q "^shaft_out_torque_Nm: 1000 Hz, 4096-sample Hann segments (df 0.2441 Hz), 50 % overlap, 56 segments" "$tmp/out" && ok || bad "table header: $(head -1 "$tmp/out")"
[ "$(grep -cE '^ +[0-9]+\.[0-9]{4} +[0-9.]+e[-+][0-9]+$' "$tmp/out")" -eq 410 ] && ok || bad "table: 410 bins up to 100 Hz"
grep -qE '^ +1 +41\.119 +0\.0118 +37\.01\.\.45\.23 +4[01]\.[0-9]{3} ' "$tmp/out" && ok || bad "table: mode 1 row: $(tail -2 "$tmp/out")"

# without --plant: the density only; its integral is the channel's variance
expect 0 "" "$T" spectrum "$tmp/ref.csv" --channel motor_torque_Nm --skip 2 --segment 1000 --json
python3 - "$tmp/out" "$tmp/ref.csv" <<'PY' && ok || bad "spectrum --json: Parseval against the CSV"
import csv, json, sys
o = json.load(open(sys.argv[1]))
assert "modes" not in o and o["segment"] == 1000 and o["df_hz"] == 1.0 and o["skip_s"] == 2
assert len(o["psd"]) == len(o["frequency_hz"]) == 501
x = [float(r["motor_torque_Nm"]) for r in csv.DictReader(open(sys.argv[2]))][2000:]
m = sum(x) / len(x)
var = sum((v - m) ** 2 for v in x) / len(x)
got = sum(o["psd"]) * o["df_hz"]
assert abs(got / var - 1) < 0.05, (got, var)  # the window-weighted variance, per segment
PY

# bad input: exit 2 and a message naming the problem
printf 't,a\n0,1\n0.001,2\n0.003,3\n' >"$tmp/uneven.csv"
printf 't,a\n0,1\n0.001,x\n' >"$tmp/text.csv"
printf 't,a\n0,1\n0.001,2\n0.002,\n0.003,1\n0.004,1\n0.005,1\n0.006,1\n0.007,1\n0.008,1\n' >"$tmp/hole.csv"
expect 2 "expected FILE.csv" "$T" spectrum
expect 2 "expected FILE.csv" "$T" spectrum --channel a
expect 2 "--channel NAME" "$T" spectrum "$tmp/ref.csv"
expect 2 "--channel NAME" "$T" spectrum "$tmp/ref.csv" --channel a,b
expect 2 "--channel" "$T" spectrum "$tmp/ref.csv" --channel no_such_channel
expect 2 "no_such.csv" "$T" spectrum "$tmp/no_such.csv" --channel a
expect 2 "not evenly spaced" "$T" spectrum "$tmp/uneven.csv" --channel a --segment 8
expect 2 "line 3" "$T" spectrum "$tmp/text.csv" --channel a
expect 2 "data row 3: no sample of a" "$T" spectrum "$tmp/hole.csv" --channel a --segment 8
expect 2 "a 16-sample segment needs at least 16" "$T" spectrum "$tmp/hole.csv" --channel a --segment 16
expect 2 "--segment" "$T" spectrum "$tmp/ref.csv" --channel a --segment 4
expect 2 "--segment" "$T" spectrum "$tmp/ref.csv" --channel a --segment 12x
expect 2 "--skip" "$T" spectrum "$tmp/ref.csv" --channel a --skip -1
expect 2 "lower --segment or --skip" "$T" spectrum "$tmp/ref.csv" --channel shaft_out_torque_Nm --skip 119
expect 2 "--band" "$T" spectrum "$tmp/ref.csv" --channel a --plant plants/pulverizer.json --band 1
expect 2 "--modes" "$T" spectrum "$tmp/ref.csv" --channel a --plant plants/pulverizer.json --modes 9
expect 2 "need --plant" "$T" spectrum "$tmp/ref.csv" --channel shaft_out_torque_Nm --modes 1
expect 2 "--fmax" "$T" spectrum "$tmp/ref.csv" --channel a --fmax 0
expect 2 "--damping-c" "$T" spectrum "$tmp/ref.csv" --channel shaft_out_torque_Nm --plant plants/pulverizer.json --damping-c 9999
expect 2 "nope.json" "$T" spectrum "$tmp/ref.csv" --channel shaft_out_torque_Nm --plant "$tmp/nope.json"
expect 2 "unknown option" "$T" spectrum "$tmp/ref.csv" --channel a --bogus
expect 0 "" "$T" spectrum --help
grep -q "usage: torsion spectrum" "$tmp/out" && ok || bad "spectrum --help"

finish
