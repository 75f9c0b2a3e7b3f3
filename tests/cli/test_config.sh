#!/bin/sh
# Configuration and start-up refusals: the file syntax (inline comments,
# strict numbers, duplicate keys, what --config may name), the token file's
# mode, and the start order: everything a start can refuse is found before
# the database is opened, by the start and by --check-config alike, with one
# message and exit 2 (bad input) or 1 (port in use); a refused start leaves
# no database and no "crash" for the next start; an existing database's own
# verdicts (in use, damaged, channels, schema, time base) are found alike,
# with exit 1, and neither the check nor the refused start writes to it.
set -u
. "$(dirname "$0")/lib.sh"
D=${TORSIOND:-build/torsiond}
printf 'ops %s rw\n' "rw-secret-token-0123" >"$tmp/tokens"
chmod 600 "$tmp/tokens"
RW="Authorization: Bearer rw-secret-token-0123"
pids=""
trap 'for p in $pids; do kill "$p" 2>/dev/null; done; rm -rf "$tmp"' EXIT

# refused WANT_STATUS MESSAGE -- torsiond args...: the exit status, the message
# on stderr, and that stderr is that one line
refused() {
    want=$1 msg=$2; shift 3
    timeout 10 "$D" "$@" >"$tmp/out" 2>"$tmp/err"; got=$?
    if [ "$got" -ne "$want" ]; then bad "$* -> exit $got, want $want: $(head -c 300 "$tmp/err")"; return; fi
    if ! grep -qF -- "$msg" "$tmp/err"; then bad "$*: stderr lacks '$msg': $(cat "$tmp/err")"; return; fi
    if [ "$(wc -l <"$tmp/err")" -ne 1 ]; then bad "$*: not one line: $(cat "$tmp/err")"; return; fi
    ok
}
check() { refused "$@" --check-config; } # the same through --check-config
# a good base: free port, temp db, the token file
good="--port 0 --db $tmp/c.db --token-file $tmp/tokens"

# ---- the file's syntax ----------------------------------------------------------------------
printf 'port = 0x50\n' >"$tmp/hex.conf"
check 2 "hex.conf:1: port: expected a whole number in decimal digits, got '0x50'" -- --config "$tmp/hex.conf" $good
printf '# c\nport = 1e2\n' >"$tmp/exp.conf"
check 2 "exp.conf:2: port: expected a whole number in decimal digits, got '1e2'" -- --config "$tmp/exp.conf"
printf 'port = 80x\n' >"$tmp/x.conf"
check 2 "x.conf:1: port: expected a whole number" -- --config "$tmp/x.conf"
printf 'speed = 0x10\n' >"$tmp/hexf.conf"
check 2 "hexf.conf:1: speed: expected a number, got '0x10'" -- --config "$tmp/hexf.conf"
printf 'bind = 127.0.0.1\nport = 8081\n\nport = 8082  # again\n' >"$tmp/dup.conf"
check 2 "dup.conf:4: key 'port' given twice (first at line 2)" -- --config "$tmp/dup.conf"
printf 'prot = 1\n' >"$tmp/unk.conf"
check 2 "unk.conf:1: unknown key 'prot'" -- --config "$tmp/unk.conf"
python3 -c "print('# ' + 'x' * 2000)" >"$tmp/long.conf"
check 2 "long.conf:1: line longer than 1023 characters" -- --config "$tmp/long.conf"
# inline comments; a '#' inside a value is kept
printf 'port = 0   # any free port\nlog_level = 6\t# info\ndb = %s/h#1.db # the db\n' "$tmp" >"$tmp/inline.conf"
"$D" --check-config --config "$tmp/inline.conf" --token-file "$tmp/tokens" >"$tmp/out" 2>"$tmp/err" &&
    grep -qF "db $tmp/h#1.db, 127.0.0.1:0" "$tmp/out" && ok || bad "inline comments: $(cat "$tmp/out" "$tmp/err")"

# ---- what --config may name: a regular file, bounded -----------------------------------------
check 2 "$tmp: is a directory, expected a configuration file" -- --config "$tmp"
t0=$(date +%s)
check 2 "/dev/zero: not a regular file" -- --config /dev/zero
mkfifo "$tmp/fifo"
check 2 "fifo: not a regular file" -- --config "$tmp/fifo"
[ $(($(date +%s) - t0)) -lt 5 ] && ok || bad "/dev/zero or a FIFO took $(($(date +%s) - t0)) s"
check 2 "nope.conf: cannot read: No such file or directory" -- --config "$tmp/nope.conf"
head -c 1048577 /dev/zero | tr '\0' '#' >"$tmp/big.conf"
check 2 "big.conf: larger than 1048576 bytes" -- --config "$tmp/big.conf"

# ---- the shipped example parses, its commented-out settings too ------------------------------
over="--port 0 --db $tmp/c.db --token-file $tmp/tokens --static-dir web --plant plants/pulverizer.json --engine-cpu -1"
"$D" --check-config --config systemd/torsiond.conf $over >"$tmp/out" 2>"$tmp/err" &&
    grep -q "configuration ok" "$tmp/out" && ok || bad "systemd/torsiond.conf: $(cat "$tmp/err")"
# every "# key = value   # comment" line of the example, uncommented
sed 's/^# \([a-z_]* = \)/\1/' systemd/torsiond.conf >"$tmp/example.conf"
grep -q '^engine_cpu = 1  *# pin' "$tmp/example.conf" && grep -q '^plant = .*# default' "$tmp/example.conf" &&
    ok || bad "example.conf: the commented-out settings were not uncommented"
"$D" --check-config --config "$tmp/example.conf" $over >"$tmp/out" 2>"$tmp/err" &&
    grep -q "configuration ok" "$tmp/out" && ok || bad "uncommented example: $(cat "$tmp/err")"
[ ! -e "$tmp/c.db" ] && ok || bad "--check-config created the database"

# ---- what a start refuses, found by --check-config alike -------------------------------------
check 2 "tokens: $tmp/none: No such file or directory" -- --port 0 --db "$tmp/c.db" --token-file "$tmp/none"
cp "$tmp/tokens" "$tmp/loose"; chmod 640 "$tmp/loose"
check 2 "tokens: $tmp/loose: permissions 0640 are too open (group or others may read or change it); run: chmod 600 $tmp/loose" -- --port 0 --db "$tmp/c.db" --token-file "$tmp/loose"
chmod 604 "$tmp/loose"
check 2 "permissions 0604 are too open" -- --port 0 --db "$tmp/c.db" --token-file "$tmp/loose"
chmod 400 "$tmp/loose"
"$D" --check-config $good --token-file "$tmp/loose" >/dev/null 2>&1 && ok || bad "token file mode 0400 refused"
printf 'ops rw-secret-token-0123 rw\nops ro-secret-token-0123 ro\n' >"$tmp/twice"; chmod 600 "$tmp/twice"
check 2 "tokens: $tmp/twice: line 2: NAME 'ops' used twice" -- --port 0 --db "$tmp/c.db" --token-file "$tmp/twice"
check 2 "api: static_dir $tmp/nope: No such file or directory" -- $good --static-dir "$tmp/nope"
check 2 "api: static_dir $tmp/tokens: not a directory" -- $good --static-dir "$tmp/tokens"
check 2 "api: bind address no.such.host.invalid: " -- $good --bind no.such.host.invalid
check 2 "api: cannot listen on 192.0.2.1:0: Cannot assign requested address (not an address of this host)" -- $good --bind 192.0.2.1
# an unusable database path; tests may run as root, whom mode bits do not stop, so: a path
# through a regular file, a directory as the database, /proc (no file can be made there)
check 2 "db: directory $tmp/tokens: Not a directory" -- $good --db "$tmp/tokens/t.db"
mkdir "$tmp/dir.db"
check 2 "db: $tmp/dir.db: not a regular file" -- $good --db "$tmp/dir.db"
check 2 "db: directory /proc: cannot create files there (" -- $good --db /proc/torsiond.db
check 2 "db: directory $tmp/a/b does not exist and cannot be created: directory $tmp/a: No such file or directory" -- $good --db "$tmp/a/b/t.db"
if [ "$(id -u)" -ne 0 ]; then
    mkdir "$tmp/ro"; chmod 500 "$tmp/ro"
    check 2 "db: directory $tmp/ro: cannot create files there (Permission denied)" -- $good --db "$tmp/ro/t.db"
fi
# a plant whose shafts are too stiff for the hybrid model (G x 1e10): the model's reason, exit 2;
# with the FEM engine, the modes the API lists (hybrid model) refuse it alike
python3 - "$tmp/g10.json" <<'PY'
import json, sys
p = json.load(open("plants/pulverizer.json"))
for e in p["elements"]:
    if e["type"] == "shaft":
        e["G"] *= 1e10
json.dump(p, open(sys.argv[1], "w"))
PY
check 2 "torsiond: hybrid: mode 1 at 4.51 Hz not resolved at working precision: rounding of the shafts' stiffness" -- $good --plant "$tmp/g10.json"
grep -q "use the FEM model" "$tmp/err" && ! grep -q "value out of range" "$tmp/err" && ok || bad "stiff shafts: $(cat "$tmp/err")"
check 2 "torsiond: api: the modes GET /api/v1/model/eigen lists (hybrid model, rigid housing): hybrid: mode 1 at 4.94 Hz" -- $good --plant "$tmp/g10.json" --model fem
printf 'damping_Nspm = 1e12\n' >"$tmp/c1.conf"
check 2 "setpoints.damping_Nspm: must be in" -- $good --config "$tmp/c1.conf"
ls -A "$tmp" | grep -q torsiond-probe && bad "a probe file was left behind" || ok

# ---- the start order: a refused start leaves no trace and no crash ---------------------------
run="$tmp/run" # the database's directory: created by the first good start only
db="$run/t.db"
start() { # start [flags...]: sets $pid and $good_url from the log
    "$D" --port 0 --db "$db" --speed 4 "$@" 2>"$tmp/log" &
    pid=$!; pids="$pids $pid"
    wait_ready "$tmp/log" && return 0
    bad "daemon did not become ready: $not_ready"
    return 1
}
# another daemon holds a port
: >"$tmp/olog"
"$D" --port 0 --db "$tmp/other.db" 2>"$tmp/olog" &
opid=$!; pids="$pids $opid"
wait_ready "$tmp/olog" || bad "other daemon: $not_ready"
oport=$port
refused_start() { # as refused, for a real start against $db
    refused "$@"
    [ ! -e "$run" ] && ok || bad "refused start ($*) created $(ls "$run")"
}
refused_start 2 "tokens: $tmp/none: No such file or directory" -- --port 0 --db "$db" --token-file "$tmp/none"
chmod 640 "$tmp/loose"
refused_start 2 "permissions 0640 are too open" -- --port 0 --db "$db" --token-file "$tmp/loose"
refused_start 2 "api: bind address no.such.host.invalid: " -- --port 0 --db "$db" --bind no.such.host.invalid
refused_start 1 "api: cannot listen on 127.0.0.1:$oport: Address already in use" -- --port "$oport" --db "$db"
refused_start 2 "api: static_dir $tmp/nope" -- --port 0 --db "$db" --static-dir "$tmp/nope"
refused_start 2 "torsiond: hybrid: mode 1 at 4.51 Hz not resolved" -- --port 0 --db "$db" --plant "$tmp/g10.json"
refused_start 2 "torsiond: api: the modes GET /api/v1/model/eigen lists" -- --port 0 --db "$db" --plant "$tmp/g10.json" --model fem
# --check-config finds the port in use too: a start would not get past it
check 1 "api: cannot listen on 127.0.0.1:$oport: Address already in use" -- --port "$oport" --db "$db"
grep -q "tokens: tokens:\|api: api:" "$tmp/err" && bad "doubled prefix: $(cat "$tmp/err")" || ok

# a good start after those: a fresh database, no crash; writes work with the token file
start --token-file "$tmp/tokens" || { finish; exit 1; }
[ "$(curl -s "$base/api/v1/status" | python3 -c 'import json,sys; print(json.load(sys.stdin)["crashed_last_run"])')" = False ] &&
    ok || bad "crashed_last_run after refused starts on a fresh db"
code=$(curl -s -o /dev/null -w '%{http_code}' -X PUT -H "$RW" -d '{"damping_mode":"off"}' "$base/api/v1/setpoints")
[ "$code" = 200 ] && ok || bad "PUT with the token: $code"
grep -q "no token_file" "$tmp/log" && bad "warned of no token_file with one" || ok
kill -TERM "$pid"; wait "$pid"; [ $? -eq 0 ] && ok || bad "clean stop"
sum() { cat "$db"* | md5sum; }
before=$(sum); files=$(ls "$run")
# refused starts against the existing database change nothing in it
refused 2 "tokens: $tmp/none" -- --port 0 --db "$db" --token-file "$tmp/none"
refused 1 "Address already in use" -- --port "$oport" --db "$db"
refused 2 "api: bind address no.such.host.invalid" -- --port 0 --db "$db" --bind no.such.host.invalid
[ "$(sum)" = "$before" ] && [ "$(ls "$run")" = "$files" ] && ok || bad "a refused start changed $run: $(ls -l "$run")"
# no token file: the start warns; the next start reports no crash
start || { finish; exit 1; }
[ "$(curl -s "$base/api/v1/status" | python3 -c 'import json,sys; print(json.load(sys.stdin)["crashed_last_run"])')" = False ] &&
    ok || bad "crashed_last_run after refused starts on an existing db"
grep -q "<4>api: no token_file: every write is refused (401)" "$tmp/log" && ok || bad "no warning without token_file: $(cat "$tmp/log")"
code=$(curl -s -o /dev/null -w '%{http_code}' -X PUT -H "$RW" -d '{"damping_mode":"off"}' "$base/api/v1/setpoints")
[ "$code" = 401 ] && ok || bad "PUT without a token file: $code"
kill -TERM "$pid"; wait "$pid"; [ $? -eq 0 ] && ok || bad "clean stop"
kill -TERM "$opid"; wait "$opid"

# ---- an existing database's own verdicts: --check-config finds them, read only -----------------
# (docs/operations.md, "Start", step 5): in use, damaged, another channel list, a newer schema,
# a time base that does not fit the speed; each refused by --check-config and by a start alike
# (exit 1, the same one line), neither of which changes a byte or a name in the directory
vd="$tmp/verdicts"
mkdir "$vd"
state() { (cd "$vd" && ls -A && md5sum -- *); } # the listing and every file's bytes
same() { # same MESSAGE torsiond-args...
    msg=$1; shift
    before=$(state)
    check 1 "$msg" -- --port 0 --token-file "$tmp/tokens" "$@"
    cp "$tmp/err" "$tmp/err.check"
    [ "$(state)" = "$before" ] && ok || bad "--check-config $* changed $vd: $(ls -A "$vd")"
    refused 1 "$msg" -- --port 0 --token-file "$tmp/tokens" "$@"
    norm='s/is [0-9]* s ahead/is N s ahead/' # the clock moves between the two
    [ "$(sed "$norm" "$tmp/err")" = "$(sed "$norm" "$tmp/err.check")" ] && ok ||
        bad "start and --check-config differ: $(cat "$tmp/err.check" "$tmp/err")"
    [ "$(state)" = "$before" ] && ok || bad "a refused start ($*) changed $vd: $(ls -A "$vd")"
}
rt="$vd/rt.db"
"$D" --port 0 --db "$rt" --token-file "$tmp/tokens" 2>"$tmp/vlog" &
vpid=$!; pids="$pids $vpid"
if wait_ready "$tmp/vlog"; then
    names=$(ls -A "$vd")
    check 1 "storage: database $rt is in use by another process (pid $vpid holds $rt.lock): stop it, or use another database file" -- --port 0 --db "$rt" --token-file "$tmp/tokens"
    [ "$(ls -A "$vd")" = "$names" ] && ok || bad "--check-config beside the daemon: $(ls -A "$vd"), was $names"
    [ "$(cat "$rt.lock")" = "$vpid" ] && ok || bad "the lock file no longer names the daemon: $(cat "$rt.lock")"
else
    bad "daemon on $rt: $not_ready"
fi
kill -TERM "$vpid"; wait "$vpid"
# cleanly stopped, the lock file removed: accepted, and nothing appears (no -wal, -shm or lock)
rm -f "$rt.lock"
before=$(state)
"$D" --check-config --port 0 --db "$rt" --token-file "$tmp/tokens" >"$tmp/out" 2>"$tmp/err" &&
    grep -q "configuration ok" "$tmp/out" && ok || bad "--check-config on a good database: $(cat "$tmp/err")"
[ "$(state)" = "$before" ] && ok || bad "--check-config on a good database changed $vd: $(ls -A "$vd")"
cp "$rt" "$vd/trunc.db"
truncate -s $(($(stat -c %s "$rt") / 2)) "$vd/trunc.db"
same "storage: database $vd/trunc.db is damaged (" --db "$vd/trunc.db"
grep -qF "sqlite3 $vd/trunc.db .dump | sed" "$tmp/err" && ok || bad "damaged: no way out given: $(cat "$tmp/err")"
cp "$rt" "$vd/ch.db"
sqlite3 "$vd/ch.db" "UPDATE channels SET name = 'motor_speed_Hz' WHERE id = 0"
same "storage: channels[0]: file $vd/ch.db has \"motor_speed_Hz\", config \"motor_speed_rpm\"" --db "$vd/ch.db"
cp "$rt" "$vd/v4.db"
sqlite3 "$vd/v4.db" "UPDATE meta SET value = '4' WHERE key = 'schema_version'"
same "storage: schema_version: file $vd/v4.db has \"4\", this build reads 1 to 3" --db "$vd/v4.db"
same "storage: database $rt holds wall-clock time (real-time runs; newest sample " --db "$rt" --speed 4
"$D" --port 0 --db "$vd/sim.db" --speed 1000 --token-file "$tmp/tokens" 2>"$tmp/vlog" &
vpid=$!; pids="$pids $vpid"
wait_ready "$tmp/vlog" || bad "daemon on sim.db: $not_ready"
sleep 1
kill -TERM "$vpid"; wait "$vpid"
same "storage: database $vd/sim.db holds simulated time (it was written faster than real time); its newest sample (" --db "$vd/sim.db" --speed 1
grep -q "s ahead of the wall clock. At speed 1 frames are stamped with the wall clock" "$tmp/err" && ok || bad "simulated at speed 1: $(cat "$tmp/err")"
"$D" --check-config --port 0 --db "$vd/sim.db" --speed 4 --token-file "$tmp/tokens" >"$tmp/out" 2>"$tmp/err" &&
    grep -q "configuration ok" "$tmp/out" && ok || bad "a simulated database at speed 4: $(cat "$tmp/err")"

finish
