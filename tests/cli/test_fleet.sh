#!/bin/sh
# A fleet under a real Prometheus (docs/fleet.md): three torsiond instances on
# free loopback ports (three damping modes), a Prometheus server (Debian's
# `prometheus`) started here with a generated config scraping them every
# second, and PromQL through its HTTP API: each instance's shaft-torque
# peak-to-peak, damping mode and alarm state (one drive is driven into the
# resonance and its torque alarm raises); then every query of the Grafana
# dashboard (docs/grafana/torsiond.json) run against the same Prometheus;
# `promtool check config` on docs/prometheus/prometheus.yml and `promtool check
# metrics` on each instance's /metrics. Stops exactly what it started.
. tests/cli/lib.sh
D=${TORSIOND:-build/torsiond}
PY=$(command -v python3)
pids=""
cleanup() { for p in $pids; do kill "$p" 2>/dev/null; done; for p in $pids; do wait "$p" 2>/dev/null; done; rm -rf "$tmp"; }
trap cleanup EXIT

for tool in prometheus promtool; do
    command -v $tool >/dev/null 2>&1 && ok || { bad "$tool missing: install the Debian package prometheus (scripts/deps.sh check as root)"; finish; exit 1; }
done

# ---- the fleet ----------------------------------------------------------------------------
targets=""
rw=$(head -c 18 /dev/urandom | base64 | tr '+/' '-_')
printf 'ops %s rw\n' "$rw" >"$tmp/tokens"
chmod 600 "$tmp/tokens"
for drive in mill-a:semi-active mill-b:constant mill-c:off; do
    name=${drive%%:*} mode=${drive#*:}
    "$D" --port 0 --db "$tmp/$name.db" --damping "$mode" --token-file "$tmp/tokens" 2>"$tmp/$name.log" &
    pids="$pids $!"
    if wait_ready "$tmp/$name.log"; then ok; else bad "$name did not become ready: $not_ready"; finish; exit 1; fi
    targets="$targets      - targets: [\"127.0.0.1:$port\"]
        labels: {drive: $name}
"
    echo "$name $port $mode" >>"$tmp/fleet"
done

# mill-c, undamped, into the sub-harmonic resonance (k = 0.425): its torque alarm raises
curl -s -o "$tmp/out" -w '%{http_code}' --max-time 5 -X POST -H "Authorization: Bearer $rw" \
    -d '{"load":{"k":0.425}}' "http://127.0.0.1:$port/api/v1/scenario" | grep -q '^2' && ok ||
    bad "mill-c: scenario: $(cat "$tmp/out")"

# ---- Prometheus, scraping every second ------------------------------------------------------
pport=$("$PY" -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
cat >"$tmp/prometheus.yml" <<EOC
global: {scrape_interval: 1s, evaluation_interval: 1s}
scrape_configs:
  - job_name: torsiond
    scrape_timeout: 900ms
    static_configs:
$targets
EOC
promtool check config "$tmp/prometheus.yml" >"$tmp/out" 2>&1 && ok || bad "generated config: $(cat "$tmp/out")"
prometheus --config.file="$tmp/prometheus.yml" --storage.tsdb.path="$tmp/tsdb" \
    --web.listen-address="127.0.0.1:$pport" --log.level=warn 2>"$tmp/prom.log" &
pids="$pids $!"
P="http://127.0.0.1:$pport"
for _ in $(seq 100); do
    [ "$(curl -s -o /dev/null -w '%{http_code}' "$P/-/ready")" = 200 ] && break
    sleep 0.1
done
[ "$(curl -s -o /dev/null -w '%{http_code}' "$P/-/ready")" = 200 ] && ok || { bad "prometheus not ready in 10 s: $(tail -3 "$tmp/prom.log")"; finish; exit 1; }

# q EXPR: an instant query; the result vector as "drive label=value ... value" lines in $tmp/q
q() {
    curl -s --max-time 5 "$P/api/v1/query" --data-urlencode "query=$1" >"$tmp/qraw" &&
    "$PY" - "$tmp/qraw" >"$tmp/q" <<'EOP'
import json, sys
d = json.load(open(sys.argv[1]))
if d.get("status") != "success":
    print("ERROR", d.get("error")); sys.exit(1)
for r in d["data"]["result"]:
    m = r["metric"]
    print(m.get("drive", "-"), " ".join(f"{k}={v}" for k, v in sorted(m.items()) if k not in ("drive", "__name__", "job", "instance")), r["value"][1])
EOP
}

# all three scraped (at most 20 s)
n=0
for _ in $(seq 40); do
    q 'up{job="torsiond"} == 1' && n=$(wc -l <"$tmp/q") && [ "$n" -eq 3 ] && break
    sleep 0.5
done
[ "$n" -eq 3 ] && ok || bad "up == 1 for $n of 3 instances: $(cat "$tmp/q")"
# the torque figures come from 1 s windows: wait for a few scrapes
sleep 3

# each drive's shaft-torque peak-to-peak (per M_n), from its own series
q 'torsiond_shaft_torque_pp_ratio{shaft="input"}'
for name in mill-a mill-b mill-c; do
    v=$(awk -v d=$name '$1 == d {print $NF}' "$tmp/q")
    "$PY" -c "import sys; v=float(sys.argv[1]); sys.exit(0 if 0 < v < 100 else 1)" "${v:-nan}" 2>/dev/null &&
        ok || bad "$name: shaft torque pp = '$v' (want a figure in (0, 100) x M_n): $(cat "$tmp/q")"
done
# each drive's damping mode, as started
q 'torsiond_damping_mode == 1'
while read -r name _ mode; do
    grep -q "^$name mode=$mode 1$" "$tmp/q" && ok || bad "$name: damping mode $mode not found: $(cat "$tmp/q")"
done <"$tmp/fleet"
# alarm state: one series per drive for the controller's fallback (0 here)
q 'torsiond_controller_fallback'
[ "$(wc -l <"$tmp/q")" -eq 3 ] && ! grep -qv ' 0$' "$tmp/q" && ok || bad "fallback: $(cat "$tmp/q")"
# every drive exports every alarm; the resonating mill-c's input-shaft alarm is raised (at most
# 30 s: the resonance builds up, then the 1 s windows and the 2 s on-delay), the others' are not
q 'count by (drive) (torsiond_alarm_active)'
[ "$(wc -l <"$tmp/q")" -eq 3 ] && ok || bad "alarm series per drive: $(cat "$tmp/q")"
raised=""
for _ in $(seq 60); do
    q 'torsiond_alarm_active{alarm="shaft_in_pp_high"} == 1'
    grep -q '^mill-c ' "$tmp/q" && { raised=1; break; }
    sleep 0.5
done
[ -n "$raised" ] && ok || bad "mill-c's shaft_in_pp_high not raised in 30 s: $(cat "$tmp/q"); pp: $(q 'torsiond_shaft_torque_pp_ratio{shaft="input"}'; cat "$tmp/q")"
grep -qE '^mill-(a|b) ' "$tmp/q" && bad "an alarm raised on a healthy drive: $(cat "$tmp/q")" || ok

# ---- the Grafana dashboard: valid JSON, every panel's query answers ------------------------------
"$PY" - docs/grafana/torsiond.json >"$tmp/exprs" <<'EOP' && ok || bad "docs/grafana/torsiond.json: $(cat "$tmp/exprs")"
import json, sys
d = json.load(open(sys.argv[1]))
assert d.get("panels"), "no panels"
assert any(v.get("name") == "instance" for v in d["templating"]["list"]), "no instance variable"
for p in d["panels"]:
    for t in p.get("targets", []):
        e = t["expr"].replace("$instance", ".+").replace("$__rate_interval", "10s")
        print(p["title"] + "\t" + e)
EOP
panels=0
while IFS="	" read -r title expr; do
    panels=$((panels + 1))
    if ! q "$expr"; then bad "dashboard panel '$title': $expr: $(cat "$tmp/q")"; continue; fi
    [ -s "$tmp/q" ] && ok || bad "dashboard panel '$title': $expr answered no series" 
done <"$tmp/exprs"
echo "grafana: $panels panel queries run against Prometheus"

# ---- the shipped config and the exposition format ------------------------------------------
promtool check config docs/prometheus/prometheus.yml >"$tmp/out" 2>&1 && ok || bad "docs/prometheus/prometheus.yml: $(cat "$tmp/out")"
while read -r name port _; do
    curl -s "http://127.0.0.1:$port/metrics" | promtool check metrics >"$tmp/out" 2>&1 && ok ||
        bad "$name /metrics: promtool check metrics: $(cat "$tmp/out")"
done <"$tmp/fleet"
finish
