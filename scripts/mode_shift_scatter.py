#!/usr/bin/env python3
"""The scatter of the tracked modes against the daemon's learned baseline, and
the shift a 10 % softer coupling_3 gives (docs/spectrum.md §6).

For each damping mode (off, semi-active) and seed: a rig-mode torsiond on a
loopback port (mode_baseline_s = 60, spectrum_window_s = 60), fed with
`torsion replay` in 5 s chunks: 300 s of the reference drive (seed s), then
300 s of the drive with coupling_3 x 0.9 (seed s + 10). After each chunk the
housing angle's tracked modes are read from GET /api/v1/spectrum. Prints, per
run, the largest |shift| of the reference once the baseline is fixed and the
smallest |shift| of mode 1 once the window holds only the softened drive,
and the mean tracked change against torsion eigen --operating nominal's.

    python3 scripts/mode_shift_scatter.py [--seeds 1,2,3,4,5] [--build build]

Needs about 20 s a run. Starts and stops its own daemons (by PID), loopback
only, files in a temporary directory.
"""
import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request

CHUNK_S = 5.0


def eigen(torsion, plant, c):
    out = subprocess.run([torsion, "eigen", "--operating", "nominal", "--damping-c", str(c),
                          "--json"] + (["--plant", plant] if plant else []),
                         capture_output=True, text=True, check=True).stdout
    return [m["frequency_hz"] for m in json.loads(out)["modes"]
            if 35 < m["frequency_hz"] < 60 and m["damping_ratio"] < 0.1]


def simulate(torsion, plant, seed, damping, path):
    subprocess.run([torsion, "simulate", "--load", "stochastic", "--seed", str(seed),
                    "--duration", "302", "--damping", damping, "--out", path]
                   + (["--plant", plant] if plant else []),
                   capture_output=True, check=True)
    rows = open(path).read().splitlines()
    head, body = rows[0], [r for r in rows[1:] if float(r.split(",", 1)[0]) >= 2.0]
    n = int(CHUNK_S * 1000)
    chunks = []
    for i in range(0, len(body), n):
        p = "%s.%03d.csv" % (path, i // n)
        with open(p, "w") as f:
            f.write(head + "\n" + "\n".join(body[i:i + n]) + "\n")
        chunks.append(p)
    return chunks


def get(base, path):
    """The JSON answer, or None on a 503 (no density yet)."""
    try:
        with urllib.request.urlopen(base + path, timeout=10) as r:
            return json.loads(r.read())
    except urllib.error.HTTPError as e:
        if e.code == 503:
            return None
        raise


def run(args, tmp, damping, seed, soft_plant):
    T = os.path.join(args.build, "torsion")
    D = os.path.join(args.build, "torsiond")
    ref = simulate(T, None, seed, damping, os.path.join(tmp, "ref%d.csv" % seed))
    soft = simulate(T, soft_plant, seed + 10, damping, os.path.join(tmp, "soft%d.csv" % seed))
    conf = os.path.join(tmp, "rig.conf")
    with open(conf, "w") as f:
        f.write("source = rig\nmode_baseline_s = 60\nspectrum_window_s = 60\n")
    log = open(os.path.join(tmp, "log"), "w+")
    db = os.path.join(tmp, "rig%s%d.db" % (damping, seed))
    d = subprocess.Popen([D, "--config", conf, "--port", "0", "--db", db, "--token-file",
                          os.path.join(tmp, "tokens")], stderr=log)
    try:
        port = None
        for _ in range(100):
            log.seek(0)
            m = re.search(r"listening on http://127.0.0.1:(\d+)/", log.read())
            if m:
                port = m.group(1)
                break
            time.sleep(0.05)
        if not port:
            raise RuntimeError("torsiond did not listen")
        base = "http://127.0.0.1:" + port
        t0 = int(time.time()) - 2000
        rows = []
        for phase, chunks in (("ref", ref), ("soft", soft)):
            for p in chunks:
                subprocess.run([T, "replay", p, "--to", base + "/api/v1/ingest", "--no-pace",
                                "--channels", "housing_angle_rad,shaft_in_torque_Nm,"
                                "shaft_out_torque_Nm", "--t0", str(t0), "--token-file",
                                os.path.join(tmp, "tokens"), "--token-name", "daq"],
                               capture_output=True, check=True, timeout=60)
                t0 += CHUNK_S
                want = t0 - 1.5
                for _ in range(200):
                    s = get(base, "/api/v1/spectrum?channel=housing_angle_rad&fmax=1")
                    if s and s["t"] is not None and s["t"] >= want:
                        break
                    time.sleep(0.01)
                if s:
                    rows.append((phase, s))
        return rows
    finally:
        d.terminate()
        d.wait(timeout=10)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="1,2,3,4,5")
    ap.add_argument("--build", default="build")
    ap.add_argument("--dump", help="write each run's readings to DUMP.<damping>.<seed>.json")
    ap.add_argument("--damping", default="off,semi-active")
    args = ap.parse_args()
    tmp = tempfile.mkdtemp()
    with open(os.path.join(tmp, "tokens"), "w") as f:
        f.write("daq daq-tok-scatter-0001 ingest\n")
    os.chmod(os.path.join(tmp, "tokens"), 0o600)
    plant = json.load(open("plants/pulverizer.json"))
    [e for e in plant["elements"] if e["name"] == "coupling_3"][0]["stiffness"] *= 0.9
    soft_plant = os.path.join(tmp, "soft3.json")
    json.dump(plant, open(soft_plant, "w"))
    T = os.path.join(args.build, "torsion")
    hold = int(60 / CHUNK_S)  # the default mode_shift alarm's on-delay: 60 s, 12 readings
    print("damping seed | ref after the baseline: max|shift| m1, m2; held 60 s m1 | soft, window "
          "full: min|shift| m1; held 60 s | tracked change m1 Hz, eigen | drift from the c_min "
          "model m1 ref, soft")
    for damping, c in (("off", 0), ("semi-active", 3500)):
        if damping not in args.damping.split(","):
            continue
        e_ref, e_soft = eigen(T, None, c), eigen(T, soft_plant, c)
        for seed in [int(s) for s in args.seeds.split(",")]:
            rows = run(args, tmp, damping, seed, soft_plant)
            if args.dump:
                with open("%s.%s.%d.json" % (args.dump, damping, seed), "w") as f:
                    json.dump([[p, s["t"], s["tracked"], s["baseline"]] for p, s in rows], f)
            n_ref = sum(1 for p, _ in rows if p == "ref")
            sh = lambda s, k: abs(s["tracked"][k]["shift_pct"]) if s["tracked"][k]["shift_pct"] \
                is not None else None
            ref = [s for p, s in rows[:n_ref] if not s["baseline"]["learning"] and s["baseline"]["t"]]
            soft = [s for p, s in rows[n_ref:]][int(60 / CHUNK_S):]
            r1 = [sh(s, 0) for s in ref]
            r2 = [x for x in (sh(s, 1) for s in ref) if x is not None]
            s1 = [sh(s, 0) for s in soft]
            # held: the smallest |shift| over each stretch of `hold` readings (not found: 0)
            held = lambda v: [min((x or 0) for x in v[i:i + hold]) for i in range(len(v) - hold + 1)]
            f1 = [s["tracked"][0]["freq_hz"] for s in soft if s["tracked"][0]["freq_hz"]]
            dr = lambda v: sum(s["tracked"][0]["drift_pct"] for s in v if s["tracked"][0]["found"]) \
                / max(1, sum(1 for s in v if s["tracked"][0]["found"]))
            base = rows[n_ref - 1][1]["tracked"][0]["baseline_hz"]
            mx = lambda v: "%.2f" % max(x for x in v if x is not None) if any(
                x is not None for x in v) else "-"
            mn = lambda v: "%.2f" % min(x for x in v if x is not None) if any(
                x is not None for x in v) else "-"
            print("%s %d | %s %s; %.2f | %s; %.2f | %+.3f %+.3f | %+.2f %+.2f" % (
                damping, seed, mx(r1), mx(r2), max(held(r1)), mn(s1), min(held(s1)),
                sum(f1) / len(f1) - base, e_soft[0] - e_ref[0], dr(ref), dr(soft)))
            sys.stdout.flush()


if __name__ == "__main__":
    main()
