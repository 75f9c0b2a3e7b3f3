#!/bin/sh
# torsion backup against a running torsiond (docs/operations.md, "Backup"):
# the copy, taken while the daemon writes, passes integrity_check, is one
# file, and a second torsiond started on it answers the same history as the
# live daemon over the time before the copy; an existing destination, a
# missing or foreign source and bad usage are refused with exit 2.
set -u
. "$(dirname "$0")/lib.sh"
D=${TORSIOND:-build/torsiond}
live="$tmp/live.db" copy="$tmp/copy.db"
t_start=$(date +%s)
"$D" --port 0 --db "$live" 2>"$tmp/log" &
pid=$!
if ! wait_ready "$tmp/log"; then bad "daemon did not become ready: $not_ready"; finish; exit 1; fi
live_base=$base
sleep 2.5 # the writer commits every 200 ms

t_copy=$(date +%s)
expect 0 "integrity_check ok" "$T" backup --db "$live" --out "$copy" --json
python3 -c "import json,sys; d=json.load(open('$tmp/out')); assert d['integrity']=='ok' and d['pages']>0 and d['bytes']>0, d" &&
    ok || bad "backup --json: $(cat "$tmp/out")"
grep -qF "torsion backup: $live -> $copy:" "$tmp/err" && ok || bad "backup's report: $(cat "$tmp/err")"
[ "$(sqlite3 "$copy" 'PRAGMA integrity_check')" = ok ] && ok || bad "the copy fails integrity_check"
[ ! -e "$copy-wal" ] && [ "$(sqlite3 "$copy" 'PRAGMA journal_mode')" = delete ] && ok || bad "the copy is not one file"
kill -0 "$pid" 2>/dev/null && ok || bad "torsiond stopped during the backup"

# refusals, exit 2, nothing replaced
size=$(wc -c <"$copy")
expect 2 "exists: remove it or choose another path" "$T" backup --db "$live" --out "$copy"
[ "$(wc -c <"$copy")" = "$size" ] && ok || bad "an existing copy was changed"
expect 2 "No such file or directory" "$T" backup --db "$tmp/none.db" --out "$tmp/c2.db"
sqlite3 "$tmp/other.db" 'CREATE TABLE x(a)'
expect 2 "not a torsiond database" "$T" backup --db "$tmp/other.db" --out "$tmp/c2.db"
expect 2 "--db and --out are required" "$T" backup --db "$live"
[ ! -e "$tmp/c2.db" ] && ok || bad "a refused backup left $tmp/c2.db"

# the copy answers the same history as the live database, over the time before the copy
q="/api/v1/history?channels=motor_speed_rpm,shaft_out_torque_Nm,damping_cmd_Nspm&from=$((t_start - 1))&to=$((t_copy - 1))&points=40"
code=$(curl -s -o "$tmp/h_live" -w '%{http_code}' --max-time 10 "$live_base$q")
[ "$code" = 200 ] && ok || bad "live history -> $code: $(head -c 200 "$tmp/h_live")"
"$D" --port 0 --db "$copy" 2>"$tmp/log2" &
pid2=$!
if wait_ready "$tmp/log2"; then
    grep -q "did not shut down cleanly" "$tmp/log2" && ok || bad "the restored copy does not say it was taken from a running store"
    code=$(curl -s -o "$tmp/h_copy" -w '%{http_code}' --max-time 10 "$base$q")
    [ "$code" = 200 ] && ok || bad "copy history -> $code"
    python3 - "$tmp/h_live" "$tmp/h_copy" <<'PY' && ok || bad "the copy's history differs from the live one"
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:3])
assert a == b, "differs"
n = sum(1 for ch in a["channels"].values() for x in ch["count"] if x) if isinstance(a.get("channels"), dict) else None
print("history of the copy equals the live one (%s)" % ("%d non-empty buckets" % n if n is not None else "same document"))
PY
else
    bad "torsiond on the copy did not become ready: $not_ready"
fi
kill -TERM "$pid2" 2>/dev/null; wait "$pid2"
kill -TERM "$pid"; wait "$pid"; rc=$?
[ "$rc" -eq 0 ] && ok || bad "live torsiond exited $rc"
finish
