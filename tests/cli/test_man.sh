#!/bin/sh
# The manuals in man/: each renders with `groff -ww -man -Tutf8` without a
# warning; every flag `torsiond --help` lists is an entry of torsiond(8)'s
# OPTIONS and every entry there a flag; every key `torsiond --list-config-keys`
# prints (the daemon's own key table, so keys added later are caught) is an
# entry of torsiond.conf(5)'s KEYS and every entry there a key; every command
# of `torsion --help` has its section in torsion(1) with an entry for each flag
# its `torsion COMMAND --help` lists.
set -u
. "$(dirname "$0")/lib.sh"
D=${TORSIOND:-build/torsiond}
root=$(cd "$(dirname "$0")/../.." && pwd)
man="$root/man"

if command -v groff >/dev/null 2>&1; then
    for page in torsiond.8 torsion.1 torsiond.conf.5; do
        groff -ww -man -Tutf8 "$man/$page" >"$tmp/out.txt" 2>"$tmp/warn"
        if [ -s "$tmp/warn" ] || [ ! -s "$tmp/out.txt" ]; then bad "groff $page: $(head -5 "$tmp/warn")"; else ok; fi
    done
else
    echo "test_man.sh: groff not installed: rendering skipped"
fi

# the roff source without escapes: \- is -, fonts and special characters dropped
norm() { sed -e 's/\\-/-/g' -e 's/\\f[BIRP]//g' -e 's/\\(..//g' -e 's/\\~/ /g' "$1"; }
# tags FILE START END: the entry lines (after .TP or .TQ) between a line matching
# START and the next matching END, without their macro
tags() {
    norm "$1" | awk -v s="$2" -v e="$3" '
        $0 ~ s {on = 1; next}
        on && $0 ~ e {on = 0}
        on && tag {sub(/^\.[A-Z]+ /, ""); print; tag = 0; next}
        on && /^\.(TP|TQ)/ {tag = 1}'
}
# has_word WORD FILE: WORD in FILE bounded by blanks, quotes, commas or line ends
has_word() { grep -qE "(^|[ \",])$1([ \",]|\$)" "$2"; }

# torsiond(8): the flags both ways
"$D" --help >"$tmp/help" || bad "torsiond --help failed"
grep -oE -- '(^|[[ |])--?[a-z][a-z0-9-]*' "$tmp/help" | tr -d '[ |' | sort -u >"$tmp/flags"
[ "$(wc -l <"$tmp/flags")" -ge 15 ] && ok || bad "torsiond --help lists only $(wc -l <"$tmp/flags") flags"
tags "$man/torsiond.8" '^\.SH OPTIONS' '^\.SH' >"$tmp/opt_tags"
while read -r f; do
    has_word "$f" "$tmp/opt_tags" && ok || bad "torsiond(8) OPTIONS has no entry for $f"
done <"$tmp/flags"
grep -oE -- '(^|[ ",])--?[a-z][a-z0-9-]*' "$tmp/opt_tags" | tr -d ' ",' | sort -u | while read -r f; do
    grep -qxF -- "$f" "$tmp/flags" || echo "$f"
done >"$tmp/stale"
[ ! -s "$tmp/stale" ] && ok || bad "torsiond(8) documents flags torsiond --help lacks: $(tr '\n' ' ' <"$tmp/stale")"

# torsiond.conf(5): the keys both ways
"$D" --list-config-keys >"$tmp/keys" || bad "torsiond --list-config-keys failed"
[ "$(wc -l <"$tmp/keys")" -ge 20 ] && ok || bad "only $(wc -l <"$tmp/keys") keys listed"
tags "$man/torsiond.conf.5" '^\.SH KEYS' '^\.SH' | awk '{print $1}' | tr -d '"' >"$tmp/key_tags"
while read -r k; do
    case "$k" in
    *"<"*) p=${k%%<*}; grep -q "^$p" "$tmp/key_tags" && ok || bad "torsiond.conf(5) KEYS has no entry for $k" ;;
    *) grep -qxF -- "$k" "$tmp/key_tags" && ok || bad "torsiond.conf(5) KEYS has no entry for key $k" ;;
    esac
done <"$tmp/keys"
while read -r k; do
    grep -qxF -- "$k" "$tmp/keys" || case "$k" in channel.*|alarm.*|fatigue_initial.*) ;; *) echo "$k" ;; esac
done <"$tmp/key_tags" >"$tmp/stale"
[ ! -s "$tmp/stale" ] && ok || bad "torsiond.conf(5) documents keys the daemon lacks: $(tr '\n' ' ' <"$tmp/stale")"

# torsion(1): each command's section, and its flags there
T=${TORSION:-build/torsion}
"$T" --help | awk '/^commands:/{on=1; next} on && /^  [a-z]/{print $1} on && /^$/ && n++{on=0}' >"$tmp/cmds"
[ "$(wc -l <"$tmp/cmds")" -ge 7 ] && ok || bad "torsion --help lists only $(wc -l <"$tmp/cmds") commands"
while read -r c; do
    if ! grep -qx "\.SS $c" "$man/torsion.1"; then bad "torsion(1) has no section for command $c"; continue; fi
    tags "$man/torsion.1" "^\\.SS $c\$" '^\.S[SH]' >"$tmp/cmd_tags"
    "$T" "$c" --help 2>&1 | grep -oE -- '(^|[[ (|])--[a-z0-9][a-z0-9-]*' | tr -d '[ (|' | sort -u >"$tmp/cflags"
    [ -s "$tmp/cflags" ] || bad "torsion $c --help lists no flag"
    while read -r f; do
        has_word "$f" "$tmp/cmd_tags" && ok || bad "torsion(1), $c: no entry for $f"
    done <"$tmp/cflags"
done <"$tmp/cmds"
tags "$man/torsion.1" '^\.SH OPTIONS' '^\.SH' >"$tmp/opt_tags"
for f in --help --version; do has_word "$f" "$tmp/opt_tags" && ok || bad "torsion(1) OPTIONS lacks $f"; done
"$T" --version | grep -qE '^torsion [0-9]+\.[0-9]+\.[0-9]+$' && ok || bad "torsion --version: $("$T" --version)"
finish
