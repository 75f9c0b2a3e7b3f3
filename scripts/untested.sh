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

awk '{ print $2 }' "$tmp/public" | sort -u >"$tmp/names"
# the names some test file holds as a word: one grep over the tests for all of them
grep -ohwF -f "$tmp/names" "$tmp/tests" | sort -u >"$tmp/named"
bad=0
comm -12 "$tmp/named" "$tmp/allowed" | while read -r f; do
    echo "untested: $f has a unit test now: take it out of $allow"
done >"$tmp/out"
comm -23 "$tmp/names" "$tmp/named" | comm -23 - "$tmp/allowed" | while read -r f; do
    h=$(awk -v f="$f" '$2 == f { print $1; exit }' "$tmp/public")
    echo "untested: $f ($h): no test in tests/unit or tests/fuzz names it (add one, or list it in $allow with the test that covers it)"
done >>"$tmp/out"
comm -23 "$tmp/allowed" "$tmp/names" | while read -r f; do
    echo "untested: $f is listed in $allow but no public header declares it"
done >>"$tmp/out"
n=$(wc -l <"$tmp/names")
listed=$(comm -12 "$tmp/names" "$tmp/allowed" | comm -23 - "$tmp/named" | wc -l)
[ -s "$tmp/out" ] && { cat "$tmp/out"; bad=1; }
[ "$bad" = 0 ] || exit 1
echo "untested: $((n)) public functions, $((n - listed)) named by a unit test, $((listed)) covered by the integration tests listed in $allow"
