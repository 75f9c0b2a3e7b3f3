#!/usr/bin/env python3
"""Checks what a peer (tests/cli/replay_peer.py) received from torsion replay
against the CSV it replayed and the replay's --json report: every row sent
arrives exactly once, at its CSV time plus the reported offset (and the loop's
period and the pause's shift), with the CSV's values under the expected names
and nothing else. Prints what is wrong and exits 1, or exits 0.

  replay_check.py --csv run.csv --log peer.log --report report.json
                  --format lp|csv|json|json-list [--unit-ns N]
                  [--expect csv_name=sent_name,...] [--status-ok]
--expect: the columns that must arrive (default: every column of the report's
channels, under their own names). --status-ok: only requests the peer
answered with 2xx count (HTTP)."""
import argparse
import base64
import json
import sys
from decimal import Decimal


def ns_of(text):
    return int((Decimal(text) * 1000000000).to_integral_value())


def parse_body(fmt, body, unit_ns):
    """[(t_ns, name, value)] of one body."""
    out = []
    text = body.decode("utf-8")
    if fmt == "lp":
        for line in text.splitlines():
            if not line.strip():
                continue
            meas, fields, ts = line.split(" ")
            assert meas == "torsion", "measurement %r" % meas
            for f in fields.split(","):
                k, v = f.split("=")
                out.append((int(ts) * unit_ns, k, float(v)))
    elif fmt == "csv":
        rows = text.splitlines()
        head = rows[0].split(",")
        assert head[0] == "t", "csv header %r" % rows[0]
        for r in rows[1:]:
            cells = r.split(",")
            assert len(cells) == len(head), "row %r" % r
            for k, v in zip(head[1:], cells[1:]):
                if v != "":
                    out.append((ns_of(cells[0]), k, float(v)))
    elif fmt == "json":
        d = json.loads(text, parse_float=Decimal)
        assert set(d) == {"t0", "rate_hz", "channels"}, d.keys()
        t0, rate = ns_of(str(d["t0"])), float(d["rate_hz"])
        for k, vs in d["channels"].items():
            for i, v in enumerate(vs):
                if v is not None:
                    out.append((t0 + round(i * 1e9 / rate), k, float(v)))
    else:
        for o in json.loads(text, parse_float=Decimal):
            t = ns_of(str(o.pop("t")))
            for k, v in o.items():
                out.append((t, k, float(v)))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--csv", required=True)
    ap.add_argument("--log", required=True)
    ap.add_argument("--report", required=True)
    ap.add_argument("--format", required=True)
    ap.add_argument("--unit-ns", type=int, default=1)
    ap.add_argument("--expect")
    ap.add_argument("--status-ok", action="store_true")
    a = ap.parse_args()
    rep = json.load(open(a.report))
    lines = open(a.csv).read().splitlines()
    head = lines[0].split(",")
    rows = [l.split(",") for l in lines[1:] if l.strip()]
    if a.expect:
        expect = dict(p.split("=") for p in a.expect.split(","))
    else:
        expect = {c: c for c in rep["channels"]}
    assert sorted(expect.values()) == sorted(rep["channels"]), \
        "report channels %s, expected %s" % (rep["channels"], sorted(expect.values()))
    col = {sent: head.index(name) for name, sent in expect.items()}
    t_row = {ns_of(r[0]): i for i, r in enumerate(rows)}
    n = len(rows)
    off, period = rep["offset_ns"], rep["loop_period_ns"]
    pause = rep["pause"] or {"row": 1 << 62, "shift_ns": 0}
    got = {}  # global row -> {name: value}
    errors = []
    for rec in map(json.loads, open(a.log)):
        if a.status_ok and not 200 <= rec["status"] < 300:
            continue
        for t, k, v in parse_body(a.format, base64.b64decode(rec["body"]), a.unit_ns):
            if k not in col:
                errors.append("unexpected field %s at t = %d ns" % (k, t))
                continue
            g = None
            for p in range(rep["passes"]):
                for shift in {0, pause["shift_ns"]}:
                    i = t_row.get(t - off - p * period - shift)
                    if i is None:
                        continue
                    due = pause["shift_ns"] if p * n + i >= pause["row"] else 0
                    if shift == due:
                        g = p * n + i
            if g is None:
                errors.append("t = %d ns (%s = %r) maps to no row" % (t, k, v))
                continue
            if k in got.setdefault(g, {}):
                errors.append("row %d: %s arrived twice" % (g, k))
            got[g][k] = v
    sent = rep["sent"]["rows"]
    for g in range(sent):
        r = rows[g % n]
        want = {k: float(r[c]) for k, c in col.items() if r[c] != ""}
        have = got.pop(g, {})
        if have != want:
            errors.append("row %d (CSV t = %s): got %s, want %s" % (g, r[0], have, want))
    for g in sorted(got)[:5]:
        errors.append("row %d arrived but the report says %d rows were sent" % (g, sent))
    if errors:
        print("replay_check: %d problem(s):\n  %s" % (len(errors), "\n  ".join(errors[:10])))
        sys.exit(1)
    print("replay_check: %d rows, each once, at CSV t + offset, with the CSV's values" % sent)


if __name__ == "__main__":
    main()
