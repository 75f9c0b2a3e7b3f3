#!/usr/bin/env python3
"""Figures of docs/simulation.md and docs/performance.md, computed from
`torsion simulate` runs (every figure there comes from one of these).

usage: scripts/sim_figures.py convergence|compare|validate|damping|motor|all [--torsion PATH]
       perf script -i FILE | scripts/sim_figures.py profile

  convergence  max |shaft torque| of three scenarios for dt = 1e-3 ... 1.25e-4 s
               and the relative change when dt is halved
  compare      FEM vs hybrid on the reference start-up (3 s, elastic, k = 1, off)
  validate     start-up times, quasi-static level, sub-harmonic resonance
  damping      resonance fluctuation: rigid / elastic passive vs constant:1125
  motor        the motor as a damper at the rated slip (equivalent circuit of
               plants/pulverizer.json, the formula of motor_steady_torque) and the
               stability limit of the staggered extrapolation on it
  profile      self-time shares of perf samples inside sim_step / sim_frame
Runs from the repository root; needs build/torsion (make). Python 3 only."""
import collections
import csv
import io
import re
import subprocess
import sys

MN = 143.0       # rated torque at the motor shaft, N m (DESIGN.md)
N_RATED = 1465.0  # rated motor speed, rpm
TORSION = "build/torsion"


def simulate(*args, dt=5e-4):
    """Runs torsion simulate with one output row per step; returns (columns, summary)."""
    cmd = [TORSION, "simulate", "--dt", repr(dt), "--rate", repr(1.0 / dt), *args]
    r = subprocess.run(cmd, capture_output=True, text=True, check=True)
    cols = collections.defaultdict(list)
    for row in csv.DictReader(io.StringIO(r.stdout)):
        for k, v in row.items():
            cols[k].append(float(v))
    return cols, " ".join(cmd[1:]), r.stderr.strip()


def peak(c, name, t_from=0.0):
    return max(abs(v) for t, v in zip(c["t"], c[name]) if t >= t_from - 1e-12)


def first_crossing(c, name, level):
    for t, v in zip(c["t"], c[name]):
        if v >= level:
            return t
    return float("nan")


SCENARIOS = [
    ("a", "rigid housing, k = 0.425, off, 8 s", ["--housing", "rigid", "--k", "0.425", "--duration", "8"]),
    ("b", "elastic, k = 0.425, constant:1125, 8 s",
     ["--k", "0.425", "--damping", "constant:1125", "--duration", "8"]),
    ("c", "elastic, k = 1, off, 4 s", ["--k", "1", "--duration", "4"]),
]
DTS = [1e-3, 5e-4, 2.5e-4, 1.25e-4]


def convergence():
    print("## step convergence: max |T| over the whole run, N m, one sample per step;")
    print("## 'halved' = relative change when this dt is halved (the criterion: < 0.5 % at 5e-4 s)")
    print("| scenario | dt, s | max abs shaft_in_torque_Nm | halved | max abs shaft_out_torque_Nm | halved |")
    print("| --- | --- | --- | --- | --- | --- |")
    for key, label, args in SCENARIOS:
        res = []
        for dt in DTS:
            c, cmd, _ = simulate(*args, dt=dt)
            res.append((dt, peak(c, "shaft_in_torque_Nm"), peak(c, "shaft_out_torque_Nm")))
        for i, (dt, ti, to) in enumerate(res):
            ch = ("—", "—") if i + 1 == len(res) else tuple(
                f"{100 * (x / p - 1):+.3f} %" for x, p in zip(res[i + 1][1:], (ti, to)))
            print(f"| ({key}) {label} | {dt:g} | {ti:.2f} | {ch[0]} | {to:.2f} | {ch[1]} |")
    print("commands: " + "; ".join(f"({k}) {TORSION} simulate {' '.join(a)} --dt DT --rate 1/DT"
                                   for k, _, a in SCENARIOS))


def compare():
    print("## FEM vs hybrid, reference start-up (3 s, elastic housing, k = 1, a = 1, damping off)")
    res = {}
    for model in ("hybrid", "fem"):
        c, cmd, summary = simulate("--model", model, "--duration", "3")
        res[model] = (peak(c, "shaft_in_torque_Nm"), peak(c, "shaft_out_torque_Nm"),
                      first_crossing(c, "drive_speed_rpm", 0.95 * N_RATED))
        print(f"  {cmd}\n    {summary}")
    print("| model | max abs shaft_in, N m | max abs shaft_out, N m | t95 (drive speed), s |")
    print("| --- | --- | --- | --- |")
    for m, (a, b, t) in res.items():
        print(f"| {m} | {a:.2f} | {b:.2f} | {t:.4f} |")
    h, f = res["hybrid"], res["fem"]
    print(f"| FEM - hybrid | {100 * (f[0] / h[0] - 1):+.3f} % | {100 * (f[1] / h[1] - 1):+.3f} % | "
          f"{1e3 * (f[2] - h[2]):+.1f} ms |")


def stats(c, name, t_from):
    v = [x for t, x in zip(c["t"], c[name]) if t >= t_from - 1e-12]
    return sum(v) / len(v), min(v), max(v)


def validate():
    print(f"## start-up (95 % of 1465 rpm = {0.95 * N_RATED:.2f} rpm; first crossings)")
    print("| run | motor_speed_rpm >= 95 % | drive_speed_rpm >= 95 % | motor_speed_rpm >= 1465 |")
    print("| --- | --- | --- | --- |")
    for label, args in (("reference (elastic, k = 1, off)", ["--duration", "3"]),
                        ("rigid housing, k = 1, off", ["--housing", "rigid", "--duration", "3"]),
                        ("FEM, reference", ["--model", "fem", "--duration", "3"])):
        c, cmd, _ = simulate(*args)
        print(f"| {label}: `{cmd}` | {first_crossing(c, 'motor_speed_rpm', 0.95 * N_RATED):.4f} s | "
              f"{first_crossing(c, 'drive_speed_rpm', 0.95 * N_RATED):.4f} s | "
              f"{first_crossing(c, 'motor_speed_rpm', N_RATED):.4f} s |")
    print("## passive rigid housing, k = 1, a = 1: shaft torques for t >= 3 s (8 s run)")
    c, cmd, _ = simulate("--housing", "rigid", "--k", "1", "--duration", "8")
    print(f"  {cmd}")
    print("| channel | mean, N m | min, N m | max, N m | mean / M_n | max abs, whole run / M_n |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name in ("shaft_in_torque_Nm", "shaft_out_torque_Nm"):
        m, lo, hi = stats(c, name, 3.0)
        print(f"| {name} | {m:.2f} | {lo:.2f} | {hi:.2f} | {m / MN:.3f} | {peak(c, name) / MN:.2f} |")
    # means over whole load periods (rising edges of the retarding torque after 3 s):
    # a partial period biases the plain mean of a square-wave load by several N m
    lt = c["load_torque_Nm"]
    edges = [i for i in range(1, len(lt)) if c["t"][i] >= 3.0 and lt[i - 1] == 0 < lt[i]]
    i0, i1 = edges[0], edges[-1]
    print(f"  means over {len(edges) - 1} whole load periods, t = {c['t'][i0]:.4f} .. {c['t'][i1]:.4f} s:")
    mean = {k: sum(c[k][i0:i1]) / (i1 - i0) for k in ("shaft_in_torque_Nm", "shaft_out_torque_Nm",
                                                       "motor_torque_Nm", "load_torque_Nm",
                                                       "motor_speed_rpm")}
    print("    " + ", ".join(f"{k} {v:.2f}" for k, v in mean.items()))
    print(f"    shaft_in / M_n = {mean['shaft_in_torque_Nm'] / MN:.4f}, shaft_out / (4.25 M_n) = "
          f"{mean['shaft_out_torque_Nm'] / (4.25 * MN):.4f}, out / in = "
          f"{mean['shaft_out_torque_Nm'] / mean['shaft_in_torque_Nm']:.4f} (kappa = 4.25)")
    print("## passive rigid housing, k = 0.425, a = 1 (8 s run): max |T| / M_n (M_n = 143 N m)")
    c, cmd, _ = simulate("--housing", "rigid", "--k", "0.425", "--duration", "8")
    print(f"  {cmd}")
    print("| channel | t >= 3 s | whole run | paper |")
    print("| --- | --- | --- | --- |")
    for name, paper in (("shaft_in_torque_Nm", "about 4"), ("shaft_out_torque_Nm", "about 15")):
        print(f"| {name} | {peak(c, name, 3.0) / MN:.2f} | {peak(c, name) / MN:.2f} | {paper} |")
    for name in ("shaft_in_torque_Nm", "shaft_out_torque_Nm"):
        m, lo, hi = stats(c, name, 3.0)
        print(f"  {name} t >= 3 s: mean {m:.2f}, min {lo:.2f}, max {hi:.2f} N m "
              f"(fluctuation (max - min) / 2 = {(hi - lo) / 2 / MN:.2f} M_n)")


def motor(plant="plants/pulverizer.json"):
    """dT/domega at the rated slip, the rotor's inertia, and the stability limit
    of the coupling scheme on the scalar model J w' = -c w."""
    import cmath
    import json
    import math
    p = json.load(open(plant))
    m = p["motor"]
    w = 2 * math.pi * m["f0"]
    ws = w / m["pole_pairs"]
    V = math.sqrt(1.5) * m["U"]
    X1, X2, Xm = w * (m["L1"] - m["M"]), w * (m["L2"] - m["M"]), w * 1.5 * m["M"]
    den = complex(m["R1"], X1 + Xm)
    vth = V * 1j * Xm / den
    zth = 1j * Xm * complex(m["R1"], X1) / den

    def torque(s):  # motor_steady_torque: Thevenin form, exact
        a, b = s * zth.real + m["R2"], s * (zth.imag + X2)
        return m["pole_pairs"] / w * abs(vth) ** 2 * m["R2"] * s / (a * a + b * b)

    sn = 1 - N_RATED / (60 * ws / (2 * math.pi))
    ds = 1e-6
    dtds = (torque(sn + ds) - torque(sn - ds)) / (2 * ds)
    c = dtds / ws  # dT/domega = -(dT/ds)(ds/domega), ds/domega = -1/ws
    lin = torque(sn) / sn / ws  # secant through the origin (T linear in slip)
    J = 0.0
    for e in p["elements"]:
        if e.get("motor"):
            je = e.get("J_E")
            if je is None:
                je = math.pi * (e["outer_diameter"] ** 4 - e.get("inner_diameter", 0.0) ** 4) / 32
            J += e["density"] * (je + e.get("J_I", 0.0)) * e["length"]
    print(f"rated slip s_n = {sn:.6f}; T(s_n) = {torque(sn):.3f} N m (equivalent circuit of {plant})")
    print(f"dT/domega at s_n: exact slope {c:.2f} N m s/rad; linear approximation T_n / (s_n omega_s) "
          f"= {lin:.2f} N m s/rad")
    print(f"motor-rotor inertia (elements with \"motor\": true) J = {J:.4f} kg m^2")
    print(f"damping rate c / J = {c / J:.1f} 1/s (linear approximation: {lin / J:.1f} 1/s); "
          f"on the whole drive (0.78 kg m^2): {c / 0.78:.1f} 1/s")

    # staggered scheme (model/sim.h) on J w' = T, T_n = -c w_n (quasi-static motor):
    # predicted P_n+1 = 2 T_n - T_n-1, average acceleration w_n+1 = w_n + h/(2J) (P_n + P_n+1)
    # -> z^3 + (x - 1) z^2 + (x/2) z - x/2 = 0, x = c h / J
    def radius(x):
        co = [1.0, x - 1.0, x / 2, -x / 2]
        r = [complex(0.4, 0.9) ** k for k in range(3)]
        for _ in range(300):  # Durand-Kerner
            r = [ri - (((ri + co[1]) * ri + co[2]) * ri + co[3]) /
                 math.prod(ri - rj for j, rj in enumerate(r) if j != i) for i, ri in enumerate(r)]
        return max(abs(z) for z in r)

    lo, hi = 0.2, 3.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if radius(mid) < 1 else (lo, mid)
    h = 5e-4
    print(f"stability limit of the extrapolation: x = c h / J < {lo:.4f} (2/sqrt(3) = {2 / math.sqrt(3):.4f})")
    print(f"at h = {h:g} s: x = {c * h / J:.4f} (linear approx. {lin * h / J:.4f}), spectral radius "
          f"{radius(c * h / J):.4f} vs exact decay exp(-x) = {cmath.exp(-c * h / J).real:.4f}; "
          f"limit h* = {lo * J / c * 1e3:.2f} ms")


def damping():
    """Steady-state fluctuation at the resonance, passive vs constant damping
    (DESIGN.md: about 41 % smaller with the optimal constant damping)."""
    print("## k = 0.425, t >= 3 s of an 8 s run: half peak-to-peak (max - min) / 2 and max |T|, in M_n")
    print("| run | input (max - min)/2 | input max abs | output (max - min)/2 | output max abs |")
    print("| --- | --- | --- | --- | --- |")
    base = None
    for label, args in (("rigid housing, off", ["--housing", "rigid"]), ("elastic, off", []),
                        ("elastic, constant:1125", ["--damping", "constant:1125"])):
        c, cmd, _ = simulate("--k", "0.425", "--duration", "8", *args)
        cells = []
        for name in ("shaft_in_torque_Nm", "shaft_out_torque_Nm"):
            _, lo, hi = stats(c, name, 3.0)
            cells += [(hi - lo) / 2 / MN, peak(c, name, 3.0) / MN]
        base = base or cells
        print(f"| {label}: `{cmd}` | " + " | ".join(
            f"{x:.2f} ({100 * (x / b - 1):+.1f} %)" for x, b in zip(cells, base)) + " |")


def profile():
    """Leaf-symbol shares of `perf script` samples whose call chain passes
    through sim_step or sim_frame (inlined leaves named with their host)."""
    counts = collections.Counter()
    total = kept = 0

    def parse(line):
        m = re.match(r"\s*[0-9a-f]+\s+(\S+)\s+\((.*)\)", line)
        if not m:
            return ("?", "?")
        return (re.sub(r"\+0x[0-9a-f]+$", "", m.group(1)), m.group(2).rsplit("/", 1)[-1])

    def flush(block):
        nonlocal total, kept
        if not block:
            return
        total += 1
        fr = [parse(x) for x in block[1:]]
        if fr and any(s in ("sim_step", "sim_frame") for s, _ in fr):
            kept += 1
            host = next((f for f in fr if f[1] != "inlined"), ("?", "?"))
            leaf = fr[0][0] if fr[0][1] != "inlined" else f"{fr[0][0]} in {host[0]}"
            counts[(leaf, host[1])] += 1

    block = []
    for line in sys.stdin:
        if line.strip():
            block.append(line.rstrip())
        else:
            flush(block)
            block = []
    flush(block)
    if not kept:
        sys.exit("profile: no samples inside sim_step/sim_frame (perf record --call-graph dwarf?)")
    print(f"samples {total}, inside sim_step/sim_frame {kept} ({100 * kept / total:.1f} %)")
    for (s, d), n in counts.most_common(16):
        print(f"{100 * n / kept:6.2f} %  {s} ({d})")
    groups = collections.Counter()
    for (s, d), n in counts.items():
        if d.startswith(("libblas", "liblapack")):
            g = "band LU solve: LAPACKE_dgbtrs (NaN checks, dgbtrs, dger, dtbsv)"
        elif d.startswith("libm") or s.startswith("kernel in"):
            g = "libm: sin/cos (supply voltage, load sgn sin), hypot"
        elif s.startswith("band_mv"):
            g = "band_mv: Newmark right-hand side M t1 + C t2"
        elif s.startswith(("motor", "inductances")):
            g = "motor right-hand side, torque, current (without libm)"
        elif s.startswith("dot in"):
            g = f"dense dot products in {s[7:]}"
        else:
            g = s if n / kept > 0.01 else "other (< 1 % each)"
        groups[g] += n
    print("grouped:")
    for g, n in groups.most_common():
        print(f"{100 * n / kept:6.2f} %  {g}")


def main(argv):
    global TORSION
    if "--torsion" in argv:
        i = argv.index("--torsion")
        TORSION = argv[i + 1]
        del argv[i:i + 2]
    what = argv[1] if len(argv) == 2 else ""
    table = {"convergence": [convergence], "compare": [compare], "validate": [validate],
             "motor": [motor], "damping": [damping],
             "all": [motor, convergence, compare, validate, damping], "profile": [profile]}
    if what not in table:
        sys.exit(__doc__)
    for f in table[what]:
        f()


if __name__ == "__main__":
    main(sys.argv)
