#!/bin/sh
# Schema upgrades through the real torsiond (docs/storage.md, schema_version):
# a database turned back into schema 1 (rollup_1s keyed time first) passes
# --check-config, is upgraded in place at the start (through version 2, key
# channel first, to 3, the condition-monitoring series) and answers the same
# history as before, from raw samples and from the 1 s rollups; a schema-2
# file (no cm tables) is upgraded to 3 and then stores the cm series; a
# newer version is refused, by the start and by
# --check-config alike, with exit 1 and a message naming it, and the file
# is left as it was.
set -u
. "$(dirname "$0")/lib.sh"
D=${TORSIOND:-build/torsiond}
db="$tmp/t.db"
t_start=$(date +%s)
"$D" --port 0 --db "$db" 2>"$tmp/log" &
pid=$!
if ! wait_ready "$tmp/log"; then bad "daemon did not become ready: $not_ready"; finish; exit 1; fi
sleep 3.5
t_q=$(date +%s)
# raw buckets (0.1 s) and 1 s rollup buckets (2 s)
q_raw="/api/v1/history?channels=motor_speed_rpm,shaft_in_torque_Nm&from=$((t_start - 1))&to=$((t_q - 1))&points=30"
q_1s="/api/v1/history?channels=motor_speed_rpm,shaft_in_torque_Nm&from=$((t_start - 1))&to=$((t_q - 1))&points=2"
curl -s --max-time 10 -o "$tmp/raw_before" "$base$q_raw"
curl -s --max-time 10 -o "$tmp/1s_before" "$base$q_1s"
grep -q '"tier":"1s"' "$tmp/1s_before" && ok || bad "the 2 s buckets are not from the 1 s tier: $(head -c 300 "$tmp/1s_before")"
kill -TERM "$pid"; wait "$pid"

# back to schema 1, as a build of that version wrote it
sqlite3 "$db" "CREATE TABLE old(channel INTEGER NOT NULL, t INTEGER NOT NULL, count INTEGER NOT NULL,
  min REAL, max REAL, sum REAL, sumsq REAL, PRIMARY KEY(t, channel)) WITHOUT ROWID;
  INSERT INTO old SELECT * FROM rollup_1s; DROP TABLE rollup_1s; ALTER TABLE old RENAME TO rollup_1s;
  DROP TABLE cm_series; DROP TABLE cm_series_names;
  UPDATE meta SET value = '1' WHERE key = 'schema_version';"
rows=$(sqlite3 "$db" 'SELECT count(*) FROM rollup_1s')
[ "$rows" -gt 0 ] && ok || bad "no 1 s rollups to upgrade"
expect 0 "" "$D" --check-config --port 0 --db "$db"
grep -q "configuration ok" "$tmp/out" && ok || bad "--check-config on a schema-1 file: $(cat "$tmp/out" "$tmp/err")"
[ "$(sqlite3 "$db" "SELECT value FROM meta WHERE key = 'schema_version'")" = 1 ] && ok || bad "--check-config changed the file"

"$D" --port 0 --db "$db" 2>"$tmp/log" &
pid=$!
if wait_ready "$tmp/log"; then
    [ "$(sqlite3 "$db" "SELECT value FROM meta WHERE key = 'schema_version'")" = 3 ] && ok || bad "not upgraded to 3"
    sqlite3 "$db" "SELECT sql FROM sqlite_master WHERE name = 'rollup_1s'" | grep -q 'PRIMARY KEY(channel, t)' &&
        ok || bad "rollup_1s not rekeyed: $(sqlite3 "$db" "SELECT sql FROM sqlite_master WHERE name = 'rollup_1s'")"
    curl -s --max-time 10 -o "$tmp/raw_after" "$base$q_raw"
    curl -s --max-time 10 -o "$tmp/1s_after" "$base$q_1s"
    cmp -s "$tmp/raw_before" "$tmp/raw_after" && ok || bad "raw history changed by the upgrade"
    cmp -s "$tmp/1s_before" "$tmp/1s_after" && ok || bad "1 s history changed by the upgrade: $(head -c 300 "$tmp/1s_before") vs $(head -c 300 "$tmp/1s_after")"
else
    bad "torsiond did not start on a schema-1 file: $not_ready"
fi
kill -TERM "$pid"; wait "$pid"

# schema 2, as a build of that version wrote it: no cm tables
sqlite3 "$db" "DROP TABLE cm_series; DROP TABLE cm_series_names;
  UPDATE meta SET value = '2' WHERE key = 'schema_version';"
printf 'cm_store_s = 1\n' >"$tmp/cm.conf"
"$D" --config "$tmp/cm.conf" --port 0 --db "$db" 2>"$tmp/log" &
pid=$!
if wait_ready "$tmp/log"; then
    [ "$(sqlite3 "$db" "SELECT value FROM meta WHERE key = 'schema_version'")" = 3 ] && ok || bad "2 not upgraded to 3"
    n=0
    for _ in 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20; do
        n=$(sqlite3 "$db" "SELECT count(*) FROM cm_series" 2>/dev/null || echo 0)
        [ "$n" -gt 0 ] && break
        sleep 0.25
    done
    [ "$n" -gt 0 ] && ok || bad "no cm rows in the upgraded file"
else
    bad "torsiond did not start on a schema-2 file: $not_ready"
fi
kill -TERM "$pid"; wait "$pid"

# a newer version than this build reads
sqlite3 "$db" "UPDATE meta SET value = '4' WHERE key = 'schema_version'"
sum=$(cksum <"$db")
want="schema_version: file $db has \"4\", this build reads 1 to 3"
expect 1 "$want" "$D" --port 0 --db "$db"
expect 1 "$want" "$D" --check-config --port 0 --db "$db"
[ "$(cksum <"$db")" = "$sum" ] && ok || bad "a refused start changed the newer file"
finish
