#!/usr/bin/env python3
"""The other end of torsion replay in tests/cli/test_replay.sh: an HTTP server
that takes POSTs, a UDP receiver, or an MQTT 3.1.1 subscriber. Each records
what arrives as JSON lines in --log and writes the port it listens on to
--port-file (http, udp) or touches --ready once subscribed (mqtt). Binds only
to 127.0.0.1; runs until killed (or --count messages for mqtt).

  replay_peer.py http --port-file F --log F [--plan 503x2,400,200] [--retry-after S]
                      [--close | --drop] [--chunked] [--message TEXT]
  replay_peer.py udp --port-file F --log F
  replay_peer.py mqtt --port P --topic T --ready F --log F [--count N]

--plan: the statuses of the first requests in order ("503x2" is two of them),
then 200 for every later one; status 0 never answers (the request is read
and the connection left hanging). 2xx answers carry {"samples": N} (the
samples the body holds, counted for each format), 4xx and 5xx torsiond's
error body, 503 a Retry-After header. --close answers with Connection: close,
--drop closes the connection after each answer without saying so (as a
server does with an idle keep-alive connection), --chunked sends a chunked
body."""
import argparse
import base64
import http.server
import json
import socket
import struct
import sys
import time


def count_samples(ctype, body):
    text = body.decode("utf-8", "replace")
    if ctype.startswith("text/plain"):
        n = 0
        for line in text.splitlines():
            if line.strip():
                n += len(line.split(" ")[1].split(","))
        return n
    if ctype.startswith("text/csv"):
        rows = text.splitlines()[1:]
        return sum(sum(1 for c in r.split(",")[1:] if c != "") for r in rows if r)
    d = json.loads(text)
    if isinstance(d, list):
        return sum(len(o) - 1 for o in d)
    return sum(sum(1 for v in vs if v is not None) for vs in d["channels"].values())


def http_main(a):
    plan = []
    for item in filter(None, a.plan.split(",")):
        st, _, times = item.partition("x")
        plan += [int(st)] * int(times or 1)
    log = open(a.log, "a", buffering=1)
    seen = [0]

    class H(http.server.BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"

        def log_message(self, *args):
            pass

        def do_POST(self):
            n = int(self.headers.get("Content-Length", "0"))
            body = self.rfile.read(n)
            i = seen[0]
            seen[0] += 1
            status = plan[i] if i < len(plan) else 200
            log.write(json.dumps({"n": i, "status": status, "path": self.path,
                                  "client_port": self.client_address[1],
                                  "content_type": self.headers.get("Content-Type", ""),
                                  "authorization": self.headers.get("Authorization"),
                                  "body": base64.b64encode(body).decode()}) + "\n")
            extra = {}
            if status == 0:
                time.sleep(3600)
            if 200 <= status < 300:
                out = {"samples": count_samples(self.headers.get("Content-Type", ""), body),
                       "duplicates": 0}
            elif status == 503:
                out = {"error": {"code": "busy", "message": "busy, retry later"}}
                extra["Retry-After"] = a.retry_after
            else:
                out = {"error": {"code": "bad_request", "message": a.message}}
            data = json.dumps(out).encode()
            self.send_response(status)
            self.send_header("Content-Type", "application/json")
            if a.chunked:
                self.send_header("Transfer-Encoding", "chunked")
            else:
                self.send_header("Content-Length", str(len(data)))
            for k, v in extra.items():
                self.send_header(k, v)
            if a.close:
                self.send_header("Connection", "close")
            if a.close or a.drop:
                self.close_connection = True
            self.end_headers()
            if a.chunked:
                half = len(data) // 2
                for part in (data[:half], data[half:], b""):
                    self.wfile.write(b"%x;ext=1\r\n%s\r\n" % (len(part), part))
            else:
                self.wfile.write(data)

    srv = http.server.HTTPServer(("127.0.0.1", 0), H)
    with open(a.port_file, "w") as f:
        f.write(str(srv.server_address[1]))
    srv.serve_forever()


def udp_main(a):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
    s.bind(("127.0.0.1", 0))
    with open(a.port_file, "w") as f:
        f.write(str(s.getsockname()[1]))
    log = open(a.log, "a", buffering=1)
    while True:
        d = s.recv(70000)
        log.write(json.dumps({"body": base64.b64encode(d).decode()}) + "\n")


def mqtt_packet(kind, payload):
    n, rl = len(payload), b""
    while True:
        b, n = n % 128, n // 128
        rl += bytes([b | (0x80 if n else 0)])
        if not n:
            return bytes([kind]) + rl + payload


def mqtt_read(s):
    def exact(k):
        d = b""
        while len(d) < k:
            c = s.recv(k - len(d))
            if not c:
                raise EOFError
            d += c
        return d
    h = exact(1)[0]
    n, mul = 0, 1
    while True:
        b = exact(1)[0]
        n += (b & 127) * mul
        mul *= 128
        if not b & 128:
            break
    return h, exact(n)


def mqtt_main(a):
    s = socket.create_connection(("127.0.0.1", a.port), timeout=60)
    cid = b"replay-test-sub"
    s.sendall(mqtt_packet(0x10, b"\x00\x04MQTT\x04\x02\x00\x3c" + struct.pack("!H", len(cid)) + cid))
    h, p = mqtt_read(s)
    if h >> 4 != 2 or p[1] != 0:
        sys.exit("mqtt: CONNACK refused")
    t = a.topic.encode()
    s.sendall(mqtt_packet(0x82, b"\x00\x01" + struct.pack("!H", len(t)) + t + b"\x01"))
    h, p = mqtt_read(s)
    if h >> 4 != 9 or p[2] == 0x80:
        sys.exit("mqtt: SUBACK refused")
    with open(a.ready, "w") as f:
        f.write("subscribed")
    log = open(a.log, "a", buffering=1)
    got = 0
    while a.count == 0 or got < a.count:
        h, p = mqtt_read(s)
        if h >> 4 != 3:
            continue
        qos = (h >> 1) & 3
        tl = struct.unpack("!H", p[:2])[0]
        topic, rest = p[2:2 + tl].decode(), p[2 + tl:]
        if qos:
            mid, rest = rest[:2], rest[2:]
            s.sendall(mqtt_packet(0x40, mid))
        log.write(json.dumps({"topic": topic, "qos": qos,
                              "body": base64.b64encode(rest).decode()}) + "\n")
        got += 1


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=["http", "udp", "mqtt"])
    ap.add_argument("--port-file")
    ap.add_argument("--log", required=True)
    ap.add_argument("--plan", default="")
    ap.add_argument("--retry-after", default="1")
    ap.add_argument("--close", action="store_true")
    ap.add_argument("--chunked", action="store_true")
    ap.add_argument("--drop", action="store_true")
    ap.add_argument("--message", default="line 3: field x: refused on purpose")
    ap.add_argument("--port", type=int)
    ap.add_argument("--topic")
    ap.add_argument("--ready")
    ap.add_argument("--count", type=int, default=0)
    a = ap.parse_args()
    {"http": http_main, "udp": udp_main, "mqtt": mqtt_main}[a.mode](a)


if __name__ == "__main__":
    main()
