#!/bin/sh
# Fault tests: the daemon attacked as a hostile or careless client and a
# failing machine would attack it. Each case once crashed, hung or lied;
# each is reproduced here so that it stays fixed (issue 9).
set -u
. "$(dirname "$0")/lib.sh"
D=${TORSIOND:-build/torsiond}
db="$tmp/t.db"

printf 'ops %s rw\n' "rw-secret-token-0123" >"$tmp/tokens"
chmod 600 "$tmp/tokens"
RW="Authorization: Bearer rw-secret-token-0123"
pid=""
# the daemon goes with the script, whatever fails
trap 'if [ -n "$pid" ]; then kill -TERM "$pid" 2>/dev/null; wait "$pid" 2>/dev/null; fi; rm -rf "$tmp"' EXIT

start() { # start [extra flags...]: sets $pid and $base
    "$D" --port 0 --db "$db" --token-file "$tmp/tokens" "$@" >/dev/null 2>"$tmp/log" &
    pid=$!
    wait_ready "$tmp/log" && return 0
    bad "daemon did not become ready: $not_ready"
    return 1
}
req() { # req EXPECTED_STATUS METHOD PATH [curl args...]: body in $tmp/body
    want=$1 m=$2 p=$3; shift 3
    got=$(curl -s -o "$tmp/body" -D "$tmp/hdr" -w '%{http_code}' -X "$m" "$base$p" "$@")
    if [ "$got" = "$want" ]; then ok; else bad "$m $p -> $got, want $want: $(head -c 300 "$tmp/body")"; fi
}
alive() { kill -0 "$pid" 2>/dev/null && ok || bad "daemon died: $1: $(tail -3 "$tmp/log")"; }
body_has() { grep -qF -- "$1" "$tmp/body" && ok || bad "body lacks '$1': $(head -c 300 "$tmp/body")"; }
# the error body is strict JSON in valid UTF-8 (python's json accepts NaN and duplicates: not used for that)
valid_error() {
    python3 -c "import json,sys; b=open('$tmp/body','rb').read(); d=json.loads(b.decode('utf-8')); assert d['error']['code'] and d['error']['message'], d" 2>"$tmp/pyerr" &&
        ok || bad "error body not JSON in UTF-8: $(head -c 300 "$tmp/body") $(tail -1 "$tmp/pyerr")"
}

start || { finish; exit 1; }
sleep 1.5
now=$(date +%s)
all=motor_speed_rpm,tool_speed_rpm,motor_torque_Nm,load_torque_Nm,shaft_in_torque_Nm,shaft_out_torque_Nm,housing_angle_rad,housing_torque_Nm,damping_Nspm,damping_cmd_Nspm,stator_current_A

# the CSV history writer overran its buffer with one bucket (heap overflow)
req 200 GET "/api/v1/history?channels=housing_torque_Nm&from=$((now-30))&to=$now&points=1&format=csv"
alive "csv, one channel, points=1"
[ "$(wc -l <"$tmp/body")" -eq 2 ] && ok || bad "csv points=1: $(cat "$tmp/body")"
req 200 GET "/api/v1/history?channels=$all&from=$((now-30))&to=$now&points=1&format=csv"
alive "csv, all channels, points=1"
req 200 GET "/api/v1/history?channels=$all&from=$((now-30))&to=$now&points=1"
alive "json, all channels, points=1"
python3 -c "import json; json.load(open('$tmp/body'))" && ok || bad "json points=1 does not parse"
req 200 GET "/api/v1/history?channels=$all&from=$((now-30))&to=$now&points=10000&format=csv"
alive "csv, all channels, points=10000"
[ "$(wc -l <"$tmp/body")" -eq 10001 ] && ok || bad "csv points=10000: $(wc -l <"$tmp/body") lines"
req 200 GET /metrics
alive "metrics"

# history times outside 1970..2200 and buckets narrower than 1 ms (huge values once overflowed)
h="/api/v1/history?channels=motor_speed_rpm"
req 400 GET "$h&from=-1.7e308&to=1.7e308"
body_has "from: must be in [0, 7258118400] (Unix seconds, 1970 to 2200), got -1.7e+308"
req 400 GET "$h&from=1e300&to=2e300"
body_has "from: must be in [0, 7258118400] (Unix seconds, 1970 to 2200), got 1e+300"
req 400 GET "$h&from=$now&to=1e100"
body_has "to: must be in [0, 7258118400] (Unix seconds, 1970 to 2200), got 1e+100"
req 400 GET "$h&from=$now&to=$now.5&points=1000"
body_has "points: at most 500 over 0.5 s (a bucket is at least 1 ms wide), got 1000"
req 200 GET "$h&from=$now&to=$now.0005&points=1"
req 200 GET "$h&from=$((now-10))&to=$now&points=10000"
alive "history limits"

# strict JSON bodies: each refused with what and where, nothing applied
put() { req "$1" PUT /api/v1/setpoints -H "$RW" --data-binary "$2"; }
req 200 GET /api/v1/setpoints
eps=$(python3 -c "import json; print(json.load(open('$tmp/body'))['epsilon'])")
put 400 '{"epsilon":3.9} garbage'
body_has "setpoints: byte 16: trailing data after the JSON value, starting 'g'"
put 400 '{"epsilon":3.9}{"epsilon":50}'
body_has "setpoints: byte 15: trailing data after the JSON value"
put 400 '{"damping_mode":"off\u0000x"}'
body_has 'setpoints.damping_mode: byte 20: \\u0000 (NUL) inside a string is refused'
put 400 '{"epsilon":2,"epsilon":50}'
body_has "setpoints.epsilon: given twice"
put 400 '{"load":{"k":0.5,"k":1}}'
body_has "setpoints.load.k: given twice"
put 400 "$(printf '\357\273\277{"epsilon":3.9}')"
body_has "setpoints: byte 0: a byte order mark (U+FEFF) is not allowed"
put 400 '{"epsilon":0003}'
body_has "setpoints.epsilon: byte 11: number '0003': leading zeros are not allowed"
put 400 '{"epsilon":1e999}'
body_has "setpoints.epsilon: byte 11: number '1e999': out of range"
req 400 POST /api/v1/scenario -H "$RW" --data-binary '{"action":"startup"} {"action":"startup"}'
body_has "scenario: byte 21: trailing data after the JSON value"
req 400 POST /api/v1/scenario -H "$RW" --data-binary '{"load":{"k":0.5},"load":{"k":1}}'
body_has "scenario.load: given twice"
req 400 POST /api/v1/scenario -H "$RW" --data-binary '{"load":{"k":1000}}'
body_has "k: must be in [0.001, 100], got 1000" # the engine's range check
req 200 GET /api/v1/setpoints
python3 -c "import json; d=json.load(open('$tmp/body')); assert d['epsilon']==$eps and d['load']['k']!=1000, d" &&
    ok || bad "a refused body changed the setpoints: $(cat "$tmp/body")"
alive "strict JSON"

# error bodies quote the client's bytes as valid UTF-8
req 400 GET "/api/v1/events?%FF%FE=1"
valid_error
req 404 GET "/api/v1/%C3%28%FF" --path-as-is
valid_error
req 400 PUT /api/v1/setpoints -H "$RW" --data-binary "$(printf '{"\377\376":1}')"
valid_error
body_has "setpoints: byte 2: invalid UTF-8 inside a string (byte 0xFF)"

# probes answer whatever credentials come with them; guarded routes do not
req 200 GET /livez -H "Authorization: Bearer wrong-token-0123456789"
req 200 GET /readyz -H "Authorization: Basic YWxpY2U6c2VjcmV0"
req 200 GET /livez -H "Authorization: Bearer"
req 401 GET /api/v1/status -H "Authorization: Bearer wrong-token-0123456789"

# Slowloris: 64 connections (the per-address limit) that send a header byte a
# second, from 127.0.0.1 like /livez. The request deadline (request_timeout_s,
# 10 s by default) closes them however active they are; /livez from the same
# address is then answered. Bounded: 64 sockets, 16 s.
python3 - "$port" >"$tmp/slow" 2>&1 <<'PY'
import socket, sys, time
port = int(sys.argv[1])
def livez():
    try:
        s = socket.create_connection(("127.0.0.1", port), timeout=1)
        s.sendall(b"GET /livez HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        data = b""
        while True:
            b = s.recv(4096)
            if not b:
                break
            data += b
        s.close()
        return data.startswith(b"HTTP/1.1 200")
    except OSError:
        return False
slow = [socket.create_connection(("127.0.0.1", port)) for _ in range(64)]
t0 = time.monotonic()
drip = b"GET /livez HTTP/1.1\r\nHost: x\r\nX-Slow: " + b"a" * 64
closed, ok_at, refused, i = {}, None, 0, 0
for s in slow:
    s.setblocking(False)
next_drip = t0
while time.monotonic() < t0 + 16 and (ok_at is None or len(closed) < len(slow)):
    now = time.monotonic()
    if now >= next_drip:
        for k, s in enumerate(slow):
            if k not in closed:
                try:
                    s.send(drip[i:i + 1])
                except OSError:
                    closed[k] = now - t0
        i += 1
        next_drip += 1
    for k, s in enumerate(slow):
        if k in closed:
            continue
        try:
            if s.recv(256) == b"":
                closed[k] = time.monotonic() - t0
        except BlockingIOError:
            pass
        except OSError:
            closed[k] = time.monotonic() - t0
    if ok_at is None:
        if livez():
            ok_at = time.monotonic() - t0
        else:
            refused += 1
    time.sleep(0.2)
first = min(closed.values()) if closed else -1
last = max(closed.values()) if closed else -1
print(f"slowloris: {len(closed)}/64 closed at {first:.1f}-{last:.1f} s; /livez refused {refused} times, "
      f"answered at {ok_at if ok_at is None else round(ok_at, 1)} s")
ok = len(closed) == 64 and 9.5 <= first and last <= 11.5 and refused > 0 and ok_at is not None and ok_at <= 12
sys.exit(0 if ok else 1)
PY
[ $? -eq 0 ] && ok || bad "$(cat "$tmp/slow")"
cat "$tmp/slow"
req 200 GET /metrics
python3 -c "import re; t=open('$tmp/body').read(); n=int(re.search(r'^torsiond_http_deadline_closed_total (\d+)$', t, re.M).group(1)); assert n >= 64, n" &&
    ok || bad "deadline closures not counted: $(grep deadline "$tmp/body")"
alive "slowloris"

# Streams whose clients never read: each is closed timeout_s (10 s) after its
# data stopped draining, and the kernel holds at most a small send buffer for
# it meanwhile (the send queues of the daemon's sockets, from /proc/net/tcp).
python3 - "$port" >"$tmp/stall" 2>&1 <<'PY'
import re, socket, sys, time
port = int(sys.argv[1])
def queues():  # send queue bytes of every socket whose local port is the daemon's
    out = []
    for f in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = open(f).read().splitlines()[1:]
        except OSError:
            continue
        for l in lines:
            p = l.split()
            if int(p[1].split(":")[1], 16) == port and p[3] == "01":  # ESTABLISHED
                out.append(int(p[4].split(":")[0], 16))
    return out
def metric(name):
    s = socket.create_connection(("127.0.0.1", port), timeout=2)
    s.sendall(b"GET /metrics HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
    data = b""
    while True:
        b = s.recv(65536)
        if not b:
            break
        data += b
    return int(re.search(rb"^" + name.encode() + rb" (\d+)$", data, re.M).group(1))
n = 8
stalled0 = metric("torsiond_http_streams_stalled_total")
socks = []
for _ in range(n):
    s = socket.socket()
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    s.connect(("127.0.0.1", port))
    s.sendall(b"GET /api/v1/stream HTTP/1.1\r\nHost: x\r\n\r\n")
    socks.append(s)
t0 = time.monotonic()
most, total, open_seen, done_at = 0, 0, 0, None
while time.monotonic() < t0 + 22:
    q = queues()
    most, total = max([most] + q), max(total, sum(q))
    o = metric("torsiond_http_streams_open")
    open_seen = max(open_seen, o)
    if o == 0 and metric("torsiond_http_streams_stalled_total") - stalled0 == n:
        done_at = time.monotonic() - t0
        break
    time.sleep(0.5)
for s in socks:
    s.close()
print(f"stalled streams: {n} open at most {open_seen}, all closed at "
      f"{done_at if done_at is None else round(done_at, 1)} s; daemon send queues at most {most} bytes "
      f"per socket, {total} in all")
sys.exit(0 if open_seen == n and done_at is not None and most <= 65536 and total <= n * 65536 else 1)
PY
[ $? -eq 0 ] && ok || bad "$(cat "$tmp/stall")"
cat "$tmp/stall"
alive "stalled streams"
req 200 GET /livez

kill -TERM "$pid"; wait "$pid"; pid=""
finish
