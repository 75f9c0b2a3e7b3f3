#!/bin/sh
# Checks that every public function has a unit test that names it: each function
# declared in a module's public headers (common/ model/ control/ storage/ api/ ingest/
# monitor/ daemon/; not the */internal.h a module keeps for itself) must appear in a
# file of tests/unit/ or tests/fuzz/, or be listed in tests/untested.allow with the
# integration test that covers it instead. Also refuses a stale list: a listed name
# that a unit test now names, or that no header declares any more.
# Prints what is wrong and exits 1; prints a one-line summary and exits 0 otherwise.
set -u
cd "$(dirname "$0")/.." || exit 2
allow=tests/untested.allow
tmp=$(mktemp -d) || exit 2
trap 'rm -rf "$tmp"' EXIT

# a declaration starts a line: a return type, the name, "(" (static inline ones too)
for h in common/*.h model/*.h control/*.h storage/*.h api/*.h ingest/*.h monitor/*.h daemon/*.h; do
    case "$h" in */internal.h) continue ;; esac
    grep -oE '^[a-z_][a-z0-9_ *]*[ *][a-z_][a-z0-9_]*\(' "$h" |
        sed -E 's/.*[ *]([a-z_][a-z0-9_]*)\($/\1/' | sed "s|^|$h |"
done | sort -k2 -u >"$tmp/public"
cat tests/unit/*.c tests/fuzz/*.c >"$tmp/tests"
# the allowed ones: "name  why" lines, # comments
sed -e 's/#.*//' "$allow" | awk 'NF { print $1 }' | sort -u >"$tmp/allowed"

bad=0 n=0 listed=0
while read -r h f; do
    n=$((n + 1))
    if grep -qw -- "$f" "$tmp/tests"; then
        if grep -qx -- "$f" "$tmp/allowed"; then
            echo "untested: $f ($h) has a unit test now: take it out of $allow"
            bad=1
        fi
    elif grep -qx -- "$f" "$tmp/allowed"; then
        listed=$((listed + 1))
    else
        echo "untested: $f ($h): no test in tests/unit or tests/fuzz names it (add one, or list it in $allow with the test that covers it)"
        bad=1
    fi
done <"$tmp/public"
awk '{ print $2 }' "$tmp/public" | sort -u >"$tmp/names"
for f in $(comm -23 "$tmp/allowed" "$tmp/names"); do
    echo "untested: $f is listed in $allow but no public header declares it"
    bad=1
done
[ "$bad" = 0 ] || exit 1
echo "untested: $n public functions, $((n - listed)) named by a unit test, $listed covered by the integration tests listed in $allow"
