# Shared helpers of the CLI test scripts (sourced): a temp dir, counters,
# and `expect STATUS SUBSTRING -- command...` checking the exit status and a
# substring of stderr (the command's stdout lands in $tmp/out).
T=${TORSION:-build/torsion}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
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
