# Shared helpers of the CLI test scripts (sourced): a temp dir, counters,
# and `expect STATUS SUBSTRING -- command...` checking the exit status and a
# substring of stderr (the command's stdout lands in $tmp/out).
T=${TORSION:-build/torsion}
tmp=$(mktemp -d)
# on any exit, a daemon the script left running ($pid, and the list $pids, as the scripts
# name them) is stopped, by PID and only while that PID is still one of ours (a torsion
# process): a script that gives up half-way (`finish; exit 1`) must not leave it behind.
# Scripts that set their own EXIT trap do this themselves.
lib_cleanup() {
    for p in ${pid:-} ${pids:-}; do
        grep -q torsion "/proc/$p/cmdline" 2>/dev/null && kill "$p" 2>/dev/null
    done
    rm -rf "$tmp"
}
trap lib_cleanup EXIT
pass=0 fail=0
ok() { pass=$((pass + 1)); }
bad() { fail=$((fail + 1)); echo "FAIL: $*"; }

expect() {
    want=$1 msg=$2; shift 2
    "$@" >"$tmp/out" 2>"$tmp/err"; got=$?
    if [ "$got" -ne "$want" ]; then bad "$* -> exit $got, want $want: $(head -c 300 "$tmp/err")"; return; fi
    if [ -n "$msg" ] && ! grep -qF -- "$msg" "$tmp/err"; then
        bad "$*: stderr lacks '$msg': $(cat "$tmp/err")"; return
    fi
    ok
}

# Prints the closing line the CI reads and sets the exit status.
finish() {
    echo "$pass passed, $fail failed"
    [ "$fail" -eq 0 ]
}

# After starting torsiond with --port 0 and stderr to LOG: waits for the
# "listening on" line and for /readyz to answer 200. Sets $port and $base;
# returns 1 when either takes over 20 s, with the log's tail, the last /readyz answer
# and the status document's engine and storage in $not_ready.
wait_ready() {
    port="" base="" not_ready=""
    for _ in $(seq 400); do # at most 20 s: a loaded machine (the loop ends when ready)
        port=$(sed -n 's|.*listening on http://127.0.0.1:\([0-9]*\)/.*|\1|p' "$1" | head -1)
        [ -n "$port" ] && break
        sleep 0.05
    done
    base="http://127.0.0.1:$port"
    code="" end=$(($(date +%s) + 20))
    while [ -n "$port" ] && [ "$(date +%s)" -le "$end" ]; do
        code=$(curl -s -m 2 -o "$tmp/.readyz" -w '%{http_code}' "$base/readyz")
        [ "$code" = 200 ] && return 0
        sleep 0.05
    done
    # what the daemon said, and why it is not ready: the last answer and its status document
    not_ready="$(tail -5 "$1") | port '${port}', last /readyz: ${code:-no answer} $(head -c 200 "$tmp/.readyz" 2>/dev/null)"
    [ -n "$port" ] && not_ready="$not_ready | status: $(curl -s -m 5 "$base/api/v1/status" | python3 -c '
import json, sys
try:
    d = json.load(sys.stdin)
except ValueError:
    sys.exit(print("not JSON"))
s = d.get("storage") or {}
print("engine", json.dumps(d.get("engine", d.get("timing")))[:300], "storage", s.get("state"), s.get("last_error"))' 2>&1)"
    return 1
}

# wait_ingest_settled [SECONDS]: after a sender has finished, waits (at most SECONDS, default
# 10) until $base's writer has no ingested samples queued and the ingest counters held still
# over 0.25 s (datagrams still in the socket are read, what was queued is committed). rig.ingest
# .stored counts what the hub handed to the writer's queue, not what is in the file yet.
wait_ingest_settled() {
    python3 - "$base" "${1:-10}" <<'PY'
import json, sys, time, urllib.request
base, end = sys.argv[1], time.time() + float(sys.argv[2])
prev = None
while True:
    d = json.load(urllib.request.urlopen(base + '/api/v1/status', timeout=5))
    g, r = d['storage']['ingest'], d.get('rig') or {}
    now = (g['stored'], g['refused'], g['busy'], g['failed'], json.dumps(r.get('ingest')),
           json.dumps(r.get('udp')))
    if g['queued_samples'] == 0 and now == prev:
        sys.exit(0)
    if time.time() > end:
        sys.exit('ingest not settled within %s s: %s' % (sys.argv[2], json.dumps(g)[:300]))
    prev = None if g['queued_samples'] else now
    time.sleep(0.25)
PY
}
