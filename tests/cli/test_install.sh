#!/bin/sh
# make install into a temporary DESTDIR: every file where it belongs with its
# mode and nothing else; the installed binaries answer --help, --version and
# --check-config with the installed example configuration, and the installed
# daemon serves the installed dashboard; another PREFIX and SYSCONFDIR are
# written into the units, manuals and configuration; make uninstall leaves no
# file, and keeps a configuration the administrator changed.
set -u
. "$(dirname "$0")/lib.sh"
repo=$(cd "$(dirname "$0")/../.." && pwd)
mk() { env -u MAKEFLAGS -u MFLAGS -u MAKELEVEL make --no-print-directory -C "$repo" "$@"; }

# expected FILE: "MODE PATH" of every file an install under /usr/local with /etc puts
expected() {
    {
        echo "755 usr/local/bin/torsion"
        echo "755 usr/local/sbin/torsiond"
        for f in index.html app.js style.css uPlot.iife.min.js uPlot.min.css; do echo "644 usr/local/share/torsiond/web/$f"; done
        echo "644 usr/local/share/man/man1/torsion.1"
        echo "644 usr/local/share/man/man5/torsiond.conf.5"
        echo "644 usr/local/share/man/man8/torsiond.8"
        for f in "$repo"/README.md "$repo"/docs/*.md "$repo"/docs/openapi.yaml; do echo "644 usr/local/share/doc/torsiond/${f##*/}"; done
        for f in "$repo"/docs/figures/*.png; do [ -f "$f" ] && echo "644 usr/local/share/doc/torsiond/figures/${f##*/}"; done
        echo "644 usr/local/share/doc/torsiond/examples/torsiond.conf"
        echo "644 etc/torsiond/torsiond.conf"
        echo "644 usr/local/lib/systemd/system/torsiond.service"
        echo "644 usr/local/lib/systemd/system/torsiond@.service"
        echo "644 usr/local/lib/sysusers.d/torsiond.conf"
        echo "644 usr/local/lib/tmpfiles.d/torsiond.conf"
    } | sort >"$1"
}
tree() { (cd "$1" && find . -type f -printf '%m %P\n' | sort); }

root="$tmp/root"
if ! mk install DESTDIR="$root" >"$tmp/install.log" 2>&1; then
    bad "make install failed: $(tail -5 "$tmp/install.log")"; finish; exit 1
fi
ok
expected "$tmp/want"
tree "$root" >"$tmp/got"
if cmp -s "$tmp/want" "$tmp/got"; then ok; else bad "installed tree differs (- wanted, + got): $(diff "$tmp/want" "$tmp/got" | grep '^[<>]' | tr '\n' ' ')"; fi
cmp -s "$repo/build/torsiond" "$root/usr/local/sbin/torsiond" && ok || bad "the installed torsiond is not build/torsiond"
grep -q '^ExecStart=/usr/local/sbin/torsiond --config /etc/torsiond/%i.conf ' "$root/usr/local/lib/systemd/system/torsiond@.service" &&
    ok || bad "torsiond@.service: $(grep ExecStart "$root/usr/local/lib/systemd/system/torsiond@.service")"
cmp -s "$root/etc/torsiond/torsiond.conf" "$root/usr/local/share/doc/torsiond/examples/torsiond.conf" && ok || bad "the configuration is not the example"
grep -q '^static_dir = /usr/local/share/torsiond/web$' "$root/etc/torsiond/torsiond.conf" && ok || bad "static_dir of the installed configuration"

# the installed binaries
D="$root/usr/local/sbin/torsiond"
expect 0 "" "$D" --help
grep -q '^usage: torsiond ' "$tmp/out" && ok || bad "installed torsiond --help: $(head -1 "$tmp/out")"
expect 0 "" "$D" --version
grep -qxF "$("$repo/build/torsiond" --version)" "$tmp/out" && ok || bad "installed torsiond --version: $(cat "$tmp/out")"
expect 0 "" "$root/usr/local/bin/torsion" --version
grep -qE '^torsion [0-9.]+$' "$tmp/out" && ok || bad "installed torsion --version: $(cat "$tmp/out")"
expect 0 "" "$root/usr/local/bin/torsion" eigen --housing rigid --json
grep -q '"frequency_hz"' "$tmp/out" && ok || bad "installed torsion eigen: $(head -c 200 "$tmp/out")"
# the installed example, with what lives outside DESTDIR pointed into it
printf 'ops install-test-token-0123 rw\n' >"$tmp/tokens"
chmod 600 "$tmp/tokens"
web="$root/usr/local/share/torsiond/web"
expect 0 "" "$D" --check-config --config "$root/etc/torsiond/torsiond.conf" --port 0 --db "$tmp/db/t.db" \
    --token-file "$tmp/tokens" --static-dir "$web"
grep -q "configuration ok" "$tmp/out" && ok || bad "--check-config: $(cat "$tmp/out" "$tmp/err")"
# a missing token file, as the example names it, is refused with exit 2
expect 2 "tokens: /etc/torsiond/tokens" "$D" --check-config --config "$root/etc/torsiond/torsiond.conf" --port 0 \
    --db "$tmp/db/t.db" --static-dir "$web"

"$D" --config "$root/etc/torsiond/torsiond.conf" --port 0 --db "$tmp/db/t.db" --token-file "$tmp/tokens" \
    --static-dir "$web" 2>"$tmp/log" &
pid=$!
if wait_ready "$tmp/log"; then
    code=$(curl -s -o "$tmp/index" -w '%{http_code}' --max-time 5 "$base/")
    [ "$code" = 200 ] && grep -q '<html' "$tmp/index" && ok || bad "GET / from the installed dashboard -> $code"
    code=$(curl -s -o /dev/null -w '%{http_code}' --max-time 5 "$base/uPlot.iife.min.js")
    [ "$code" = 200 ] && ok || bad "GET /uPlot.iife.min.js -> $code"
else
    bad "the installed torsiond did not become ready: $not_ready"
fi
kill -TERM "$pid" 2>/dev/null; wait "$pid"

# the manuals where man finds them
if command -v man >/dev/null 2>&1; then
    for p in torsiond torsion torsiond.conf; do
        MANPATH="$root/usr/local/share/man" man -w "$p" >/dev/null 2>&1 && ok || bad "man -w $p finds nothing in DESTDIR"
    done
fi

# uninstall: no file left, nor the directories install made
mk uninstall DESTDIR="$root" >"$tmp/uninstall.log" 2>&1 && ok || bad "make uninstall failed: $(tail -3 "$tmp/uninstall.log")"
left=$(cd "$root" && find . -type f | head -5)
[ -z "$left" ] && ok || bad "left after uninstall: $left"
for d in usr/local/share/torsiond usr/local/share/doc/torsiond etc/torsiond; do
    [ ! -e "$root/$d" ] && ok || bad "uninstall left $d"
done

# a changed configuration survives uninstall (and a reinstall keeps it)
mk install DESTDIR="$root" >"$tmp/install.log" 2>&1 || bad "second make install failed"
echo "port = 8181" >>"$root/etc/torsiond/torsiond.conf"
mk install DESTDIR="$root" >"$tmp/install.log" 2>&1 || bad "third make install failed"
grep -q "torsiond.conf exists: kept" "$tmp/install.log" && grep -q '^port = 8181$' "$root/etc/torsiond/torsiond.conf" &&
    ok || bad "a reinstall replaced the changed configuration"
mk uninstall DESTDIR="$root" >"$tmp/uninstall.log" 2>&1
grep -q "torsiond.conf was changed: kept" "$tmp/uninstall.log" && ok || bad "uninstall did not say it kept the configuration"
left=$(cd "$root" && find . -type f)
[ "$left" = "./etc/torsiond/torsiond.conf" ] && ok || bad "after uninstall with a changed configuration: $left"

# another PREFIX and SYSCONFDIR: the paths in what install writes follow
root2="$tmp/root2"
mk install DESTDIR="$root2" PREFIX=/opt/td SYSCONFDIR=/opt/td/etc >"$tmp/install.log" 2>&1 || bad "make install PREFIX=/opt/td failed"
u="$root2/opt/td/lib/systemd/system/torsiond@.service"
grep -q '^ExecStart=/opt/td/sbin/torsiond --config /opt/td/etc/torsiond/%i.conf ' "$u" && ok || bad "$(grep ExecStart "$u")"
grep -q '^static_dir = /opt/td/share/torsiond/web$' "$root2/opt/td/etc/torsiond/torsiond.conf" && ok || bad "static_dir with PREFIX=/opt/td"
stale=$(grep -l '/usr/local' "$root2"/opt/td/lib/systemd/system/* "$root2"/opt/td/share/man/man*/* \
    "$root2"/opt/td/etc/torsiond/* "$root2"/opt/td/lib/sysusers.d/* "$root2"/opt/td/lib/tmpfiles.d/* 2>/dev/null)
[ -z "$stale" ] && ok || bad "/usr/local left in: $stale"
[ -x "$root2/opt/td/sbin/torsiond" ] && [ -x "$root2/opt/td/bin/torsion" ] && ok || bad "binaries under /opt/td"
mk uninstall DESTDIR="$root2" PREFIX=/opt/td SYSCONFDIR=/opt/td/etc >"$tmp/uninstall.log" 2>&1
left=$(cd "$root2" && find . -type f | head -5)
[ -z "$left" ] && ok || bad "left after uninstall PREFIX=/opt/td: $left"
finish
