#!/bin/sh
# The systemd units and torsiond's side of the service protocol:
# - systemd-analyze verify passes on torsiond.service and torsiond@.service (an
#   instance of it) with no warning, on copies whose ExecStart names the built
#   binary, the man pages they cite looked up in man/;
# - systemd-analyze security --offline=yes scores each 2.0 or better (printed);
# - every hardening setting issue 13 asks for is there, each under a comment;
# - the real torsiond under a fake manager (a datagram socket in NOTIFY_SOCKET):
#   READY=1 only once it answers HTTP, WATCHDOG=1 at half of WATCHDOG_USEC,
#   RELOADING=1 then READY=1 on SIGHUP, STOPPING=1 on SIGTERM.
# The systemd-analyze checks are skipped (and say so) where it is not installed.
set -u
. "$(dirname "$0")/lib.sh"
D=${TORSIOND:-build/torsiond}
Dabs=$(cd "$(dirname "$D")" && pwd)/$(basename "$D")
root=$(cd "$(dirname "$0")/../.." && pwd)

if command -v systemd-analyze >/dev/null 2>&1; then
    mkdir -p "$tmp/units" "$tmp/man/man8" "$tmp/man/man5" "$tmp/man/man1"
    for u in torsiond.service torsiond@.service; do
        sed "s|^ExecStart=/usr/local/sbin/torsiond|ExecStart=$Dabs|" "$root/systemd/$u" >"$tmp/units/$u"
        grep -q "^ExecStart=$Dabs " "$tmp/units/$u" && ok || bad "$u: ExecStart is not /usr/local/sbin/torsiond"
    done
    cp "$root"/man/*.8 "$tmp/man/man8/" 2>/dev/null
    cp "$root"/man/*.5 "$tmp/man/man5/" 2>/dev/null
    for u in torsiond.service torsiond@mill-a.service; do
        # verify prints unknown keys and missing man pages as warnings and still exits 0
        (cd "$tmp/units" && MANPATH="$tmp/man" systemd-analyze verify "./$u") >"$tmp/verify" 2>&1; rc=$?
        if [ "$rc" -eq 0 ] && [ ! -s "$tmp/verify" ]; then ok; else bad "systemd-analyze verify $u: exit $rc: $(cat "$tmp/verify")"; fi
        (cd "$tmp/units" && systemd-analyze security --offline=yes "./$u") >"$tmp/sec" 2>&1
        line=$(grep 'Overall exposure level' "$tmp/sec")
        score=$(printf '%s\n' "$line" | sed -n 's/.*: \([0-9.]*\) .*/\1/p')
        echo "systemd-analyze security --offline=yes $u: ${score:-?} ($(printf '%s' "$line" | awk '{print $(NF-1)}'))"
        if [ -n "$score" ] && awk "BEGIN{exit !($score <= 2.0)}"; then ok; else bad "$u: exposure ${score:-unknown} > 2.0: $(grep '✗' "$tmp/sec")"; fi
    done
else
    echo "test_systemd.sh: systemd-analyze not installed: unit checks skipped"
fi

# the hardening issue 13 asks for, in both units, each line under a comment
for u in torsiond.service torsiond@.service; do
    for k in Type=notify WatchdogSec= User=torsiond Restart=on-failure ExecReload= ProtectSystem=strict \
        ProtectHome=yes PrivateTmp=yes PrivateDevices=yes ProtectKernelTunables=yes \
        ProtectKernelModules=yes ProtectKernelLogs=yes ProtectControlGroups=yes ProtectClock=yes \
        ProtectHostname=yes RestrictNamespaces=yes RestrictRealtime= LockPersonality=yes \
        MemoryDenyWriteExecute=yes NoNewPrivileges=yes \
        "RestrictAddressFamilies=AF_INET AF_INET6 AF_UNIX" CapabilityBoundingSet= \
        SystemCallFilter=@system-service SystemCallArchitectures=native UMask=0077; do
        grep -q "^$k" "$root/systemd/$u" && ok || bad "$u lacks $k"
    done
    # every setting of [Service] follows a comment or another setting of the same block
    awk '/^\[Service\]/{s=1; next} /^\[/{s=0} s && /^[A-Za-z]/ && prev=="" {print FILENAME": "$0" has no comment"; n++}
         {prev=$0} END{exit n>0}' "$root/systemd/$u" >"$tmp/nc" && ok || bad "$(cat "$tmp/nc")"
done

# the notify protocol, against a fake manager
cat >"$tmp/manager.py" <<'PY'
import socket, sys, time
s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
s.bind(sys.argv[1])
s.settimeout(1.0)
end = time.monotonic() + 30
with open(sys.argv[2], "a", buffering=1) as out:
    while time.monotonic() < end:
        try:
            m = s.recv(4096).decode()
        except socket.timeout:
            continue
        out.write("%.3f %s\n" % (time.monotonic(), m.replace("\n", " ")))
        if m.startswith("STOPPING=1"):
            break
PY
: >"$tmp/msgs"
python3 "$tmp/manager.py" "$tmp/notify" "$tmp/msgs" &
mpid=$!
for _ in $(seq 100); do [ -S "$tmp/notify" ] && break; sleep 0.05; done
NOTIFY_SOCKET="$tmp/notify" WATCHDOG_USEC=1000000 "$D" --port 0 --db "$tmp/t.db" 2>"$tmp/log" &
pid=$!
got() { awk -v m="$1" 'index($2, m) == 1 {n++} END {print n + 0}' "$tmp/msgs"; }
await() { # await MESSAGE COUNT: at most 10 s
    for _ in $(seq 200); do [ "$(got "$1")" -ge "$2" ] && return 0; sleep 0.05; done
    bad "no $1 (x$2) from torsiond: $(cat "$tmp/msgs" 2>/dev/null) $(tail -2 "$tmp/log")"; return 1
}
if await READY=1 1; then
    ok
    # READY=1 means serving: the first request after it is answered
    port=$(sed -n 's|.*listening on http://127.0.0.1:\([0-9]*\)/.*|\1|p' "$tmp/log" | head -1)
    code=$(curl -s -o /dev/null -w '%{http_code}' --max-time 5 "http://127.0.0.1:$port/readyz")
    [ "$code" = 200 ] && ok || bad "GET /readyz right after READY=1 -> $code"
    # WATCHDOG=1 at half of WATCHDOG_USEC (1 s): three within about 1.5 s
    await WATCHDOG=1 3 && ok
    w=$(grep ' WATCHDOG=1' "$tmp/msgs" | head -3 | awk 'NR==1{a=$1} NR==3{printf "%.2f", $1-a}')
    awk "BEGIN{exit !($w >= 0.8 && $w <= 1.6)}" && ok || bad "two WATCHDOG=1 intervals took $w s, want about 1"
    kill -HUP "$pid"
    await RELOADING=1 1 && ok
    grep -q ' RELOADING=1 MONOTONIC_USEC=[0-9][0-9]*$' "$tmp/msgs" && ok || bad "RELOADING=1 without MONOTONIC_USEC: $(grep RELOADING "$tmp/msgs")"
    await READY=1 2 && ok
    kill -TERM "$pid"
    await STOPPING=1 1 && ok
fi
kill -TERM "$pid" 2>/dev/null; wait "$pid"
kill "$mpid" 2>/dev/null; wait "$mpid" 2>/dev/null
finish
