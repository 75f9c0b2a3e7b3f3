#!/usr/bin/env python3
"""Checks of tests/cli/test_rig_replay.sh against a rig-mode torsiond.

raw    what GET /api/v1/raw returns for each channel of a replayed CSV, against
       the CSV: --mode exact (every row stored, nothing else), subset (what
       is stored is right; UDP loses datagrams) or acked (the first --acked
       rows, over --loop passes, are all stored; nothing else but sent rows).
       Times compare to the ms (storage keeps 1 kHz slots), values as float32
       (what storage keeps). Pages through the export with --limit, checking
       that no sample comes twice. Prints a JSON summary.
cmds   the output of build/tools/ctl_offline (per datagram: seq, the daemon's
       command, the offline one, both fallback flags, row, gap, resolved):
       commands equal to --rel, fallback flags equal (see cmd_cmds for the
       two exceptions).
watchdog  the watchdog's timing at a replay pause, from the command datagrams.
poll   the status every 20 ms into a file (t fallback stale) until a stop file.
empty  no sample of the given channels in [from, to) (the refused requests).

Only loopback URLs are queried; every loop is bounded.
"""
import argparse
import json
import os
import re
import struct
import sys
import time
import urllib.error
import urllib.request


def f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]


def ns_of(text):
    """A CSV t cell (decimal s) into ns, exactly."""
    neg = text.startswith("-")
    text = text.lstrip("+-")
    whole, _, frac = text.partition(".")
    frac = (frac + "000000000")[:9]
    v = int(whole or "0") * 1000000000 + int(frac)
    return -v if neg else v


def read_csv(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
        rows = [line.rstrip("\n").split(",") for line in f if line.strip()]
    return header, rows


def get(url, timeout=10):
    assert url.startswith("http://127.0.0.1:"), url
    try:
        with urllib.request.urlopen(url, timeout=timeout) as r:
            return r.status, dict(r.headers), r.read()
    except urllib.error.HTTPError as e:
        return e.code, dict(e.headers), e.read()


def export(base, channel, t_from, t_to, limit, fmt="json"):
    """Every page of the raw export: {ms: v}, pages, and a duplicate count."""
    out, pages, dups, cursor = {}, 0, 0, None
    for _ in range(10000):
        q = "%s/api/v1/raw?channel=%s&from=%.3f&to=%.3f&limit=%d&format=%s" % (
            base, channel, t_from, t_to, limit, fmt)
        if cursor:
            q += "&cursor=" + cursor
        st, hdr, body = get(q)
        if st != 200:
            raise AssertionError("%s: %d %s" % (q, st, body[:300]))
        pages += 1
        if fmt == "json":
            d = json.loads(body)
            assert d["channel"] == channel and len(d["t"]) == len(d["v"]) == d["count"], d.keys()
            ts, vs, cursor = d["t"], d["v"], d["next_cursor"]
        else:
            lines = body.decode().split("\n")
            assert lines[0] == "t," + channel, lines[0]
            cells = [l.split(",") for l in lines[1:] if l]
            ts, vs = [float(c[0]) for c in cells], [float(c[1]) for c in cells]
            cursor = hdr.get("X-Next-Cursor")
        assert len(ts) <= limit, (len(ts), limit)
        for t, v in zip(ts, vs):
            ms = round(t * 1000)
            if ms in out:
                dups += 1
            out[ms] = v
        if not cursor:
            return out, pages, dups
    raise AssertionError("more than 10000 pages")


def cmd_raw(a):
    header, rows = read_csv(a.csv)
    rep = json.load(open(a.report))
    channels = rep["channels"]
    # ms of each row as the replay stamped it (all passes sent)
    sent_rows = rep["sent"]["rows"]
    period = rep.get("loop_period_ns", 0) or 0
    pause = rep.get("pause") or {}
    base_ns = [ns_of(r[0]) for r in rows]
    expected = []  # (ms, row index) in sending order
    for k in range(sent_rows):
        p, i = divmod(k, len(rows))
        ns = rep["offset_ns"] + base_ns[i] + p * period
        if pause and i >= pause["row"]:
            ns += pause["shift_ns"]
        assert ns % 1000000 == 0, ns
        expected.append((ns // 1000000, i))
    t_from = expected[0][0] / 1000.0
    t_to = (max(e[0] for e in expected) + 1) / 1000.0
    acked = int(a.acked) if a.acked is not None else sent_rows
    want_ms = {ms for ms, _ in expected}
    row_of = dict(expected)
    summary = {"rows_sent": sent_rows, "channels": {}}
    stored_sets = []
    for ci, ch in enumerate(channels):
        col = header.index(ch)
        got, pages, dups = export(a.base, ch, t_from, t_to, a.limit, a.format)
        assert dups == 0, "%s: %d samples came twice over %d pages" % (ch, dups, pages)
        # nothing that was not sent
        extra = sorted(set(got) - want_ms)
        assert not extra, "%s: %d stored samples at times not sent, first %s" % (ch, len(extra), extra[:3])
        for ms, v in got.items():
            cell = rows[row_of[ms]][col]
            assert cell != "", (ch, ms)
            if f32(float(cell)) != f32(v):
                raise AssertionError("%s at %d ms: stored %r, sent %r" % (ch, ms, v, cell))
        if a.mode == "exact":
            missing = sorted(want_ms - set(got))
            assert not missing, "%s: %d samples missing, first %s" % (ch, len(missing), missing[:3])
        elif a.mode == "acked":
            need = {ms for ms, _ in expected[:acked]}
            missing = sorted(need - set(got))
            assert not missing, "%s: %d acknowledged samples missing, first %s" % (ch, len(missing), missing[:3])
        stored_sets.append(set(got))
        summary["channels"][ch] = {"stored": len(got), "pages": pages}
    # a row travels whole (one line a datagram, one batch a request)
    assert all(s == stored_sets[0] for s in stored_sets), "channels stored different rows"
    summary["rows_stored"] = len(stored_sets[0])
    print(json.dumps(summary))


def cmd_cmds(a):
    """Every datagram's command as the offline controller's, to --rel, and
    the fallback flags equal, except (1) within --edge periods of a change of
    the daemon's flag (the offline age is the datagram's stamp less
    sample_t, not the engine's clock at its read) and (2) after a gap of
    skipped datagrams the offline search could not resolve: from there the
    two may differ until they agree again for --agree datagrams in a row
    (the controller forgets: C_var's smoothing, a fallback's reset), which
    must happen within --reconverge datagrams."""
    rows = [l.split() for l in open(a.offline) if l.strip()]
    assert len(rows) > 100, len(rows)
    dfb = [int(r[3]) for r in rows]
    edges = [i for i in range(1, len(rows)) if dfb[i] != dfb[i - 1]]
    near = lambda i: any(abs(i - e) <= a.edge for e in edges)
    worst, active, gaps, exact, excused, windows = 0.0, 0, 0, 0, 0, 0
    since = None  # index where the current uncertain stretch began
    agree = 0
    for i, r in enumerate(rows):
        dc, oc, df, of = float(r[1]), float(r[2]), int(r[3]), int(r[4])
        gaps += int(r[6])
        if r[7] == "0" and since is None:
            since, agree, windows = i, 0, windows + 1
        same = df == of and abs(dc - oc) <= a.rel * max(1.0, abs(dc))
        if since is not None:
            agree = agree + 1 if same else 0
            if agree >= a.agree and r[7] == "1":
                since = None
            elif i - since > a.reconverge:
                raise AssertionError("datagram seq %s: no agreement for %d datagrams after the "
                                     "unresolved gap at seq %s" % (r[0], i - since, rows[since][0]))
            excused += 1
            continue
        if not same:
            if near(i):
                continue
            raise AssertionError("datagram seq %s: daemon %s (fallback %s), offline %s (fallback %s)"
                                 % (r[0], r[1], r[3], r[2], r[4]))
        exact += 1
        worst = max(worst, abs(dc - oc) / max(1.0, abs(dc)))
        if not df and abs(dc - a.c_base) > 1e-6:
            active += 1
    assert exact >= 0.5 * len(rows), "only %d of %d datagrams compared exactly" % (exact, len(rows))
    assert active >= a.min_active, "only %d periods compared with a command off c_base" % active
    print(json.dumps({"datagrams": len(rows), "exact": exact, "active": active, "worst_rel": worst,
                      "skipped": gaps, "uncertain_stretches": windows, "uncertain": excused,
                      "fallback_changes": len(edges)}))


def cmd_watchdog(a):
    """From the command datagrams: fallback within max_age + slack of the last
    sample before the pause, back within recover + slack of the first after."""
    rep = json.load(open(a.report))
    header, rows = read_csv(a.csv)
    p = rep["pause"]
    last_ns = rep["offset_ns"] + ns_of(rows[p["row"] - 1][0])
    first_ns = rep["offset_ns"] + ns_of(rows[p["row"]][0]) + p["shift_ns"]
    cmds = []
    pat = re.compile(r"fallback=([01])i.* (\d+)$")
    for l in open(a.cmds):
        m = pat.search(l.strip())
        if m:
            cmds.append((int(m.group(2)), int(m.group(1))))
    # the state at the pause: a stall of the machine just before it (the
    # sender or the replay held up for over rig_max_age_s) may have put the
    # controller in fallback already, and then the trip cannot be timed
    at_pause = [fb for ns, fb in cmds if ns <= last_ns]
    assert at_pause, "no datagram before the pause"
    trip = next((ns for ns, fb in cmds if ns > last_ns and fb == 1), None)
    assert trip, "no fallback after the last sample before the pause"
    dt = None
    if at_pause[-1] == 0:
        dt = (trip - last_ns) * 1e-9
        assert a.max_age <= dt + 0.002 and dt < a.max_age + a.slack, "fallback %.3f s after the last sample" % dt
    back = next((ns for ns, fb in cmds if ns > first_ns and fb == 0), None)
    assert back, "no recovery after the pause"
    dr = (back - first_ns) * 1e-9
    assert a.recover - 0.002 <= dr < a.recover + a.slack, "recovered %.3f s after samples resumed" % dr
    during = [fb for ns, fb in cmds if trip <= ns <= first_ns]
    assert during and all(during), "the fallback did not hold over the pause"
    print(json.dumps({"trip_s": None if dt is None else round(dt, 4), "recover_s": round(dr, 4)}))


def cmd_poll(a):
    end = time.time() + a.limit
    with open(a.out, "w") as out:
        while time.time() < end and not os.path.exists(a.stop):
            st, _, body = get(a.base + "/api/v1/status")
            if st == 200:
                d = json.loads(body)
                out.write("%.6f %d %d\n" % (time.time(), d["controller"]["fallback"], d["rig"]["stale"]))
                out.flush()
            time.sleep(0.02)


def cmd_empty(a):
    for ch in a.channels.split(","):
        got, _, _ = export(a.base, ch, a.t_from, a.t_to, 1000)
        assert not got, "%s: %d samples stored in [%s, %s): %s" % (ch, len(got), a.t_from, a.t_to,
                                                                  sorted(got.items())[:3])


def main():
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("raw")
    r.add_argument("--base", required=True)
    r.add_argument("--csv", required=True)
    r.add_argument("--report", required=True)
    r.add_argument("--mode", choices=["exact", "subset", "acked"], default="exact")
    r.add_argument("--acked")
    r.add_argument("--limit", type=int, default=100000)
    r.add_argument("--format", choices=["json", "csv"], default="json")
    c = sub.add_parser("cmds")
    c.add_argument("--offline", required=True)
    c.add_argument("--rel", type=float, default=1e-9)
    c.add_argument("--edge", type=int, default=3)
    c.add_argument("--c-base", type=float, default=1125)
    c.add_argument("--min-active", type=int, default=200)
    c.add_argument("--agree", type=int, default=20)
    c.add_argument("--reconverge", type=int, default=600)
    w = sub.add_parser("watchdog")
    w.add_argument("--report", required=True)
    w.add_argument("--csv", required=True)
    w.add_argument("--cmds", required=True)
    w.add_argument("--max-age", type=float, required=True)
    w.add_argument("--recover", type=float, default=0.1)
    w.add_argument("--slack", type=float, default=0.1)
    p = sub.add_parser("poll")
    p.add_argument("--base", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--stop", required=True)
    p.add_argument("--limit", type=float, default=20)
    e = sub.add_parser("empty")
    e.add_argument("--base", required=True)
    e.add_argument("--channels", required=True)
    e.add_argument("--from", dest="t_from", type=float, required=True)
    e.add_argument("--to", dest="t_to", type=float, required=True)
    a = ap.parse_args()
    try:
        {"raw": cmd_raw, "cmds": cmd_cmds, "watchdog": cmd_watchdog, "poll": cmd_poll,
         "empty": cmd_empty}[a.cmd](a)
    except AssertionError as e:
        print("rig_replay_check %s: %s" % (a.cmd, e), file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
