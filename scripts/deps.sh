#!/bin/sh
# Installs the Debian packages torsiond needs to build and test, if any is missing.
# Usage: scripts/deps.sh [build|check|docs|fuzz|bench]   (check adds what the test suite
#        needs, docs what scripts/figures.sh needs: gnuplot and python3; check installs
#        Chromium, a font and Node.js for the dashboard test in tests/web; fuzz installs
#        clang and its libFuzzer runtime for make fuzz; check installs the mosquitto broker
#        and its clients (mosquitto_sub, mosquitto_pub) and openssl for tests/unit/test_mqtt.c,
#        tests/cli/test_replay.sh and tests/cli/test_rig_mqtt.sh, without leaving Debian's
#        mosquitto service running; bench installs what make bench runs: InfluxDB
#        1.x, the anchor of bench/ingest.sh, and wrk for bench/daemon.sh; check installs
#        prometheus (the server and promtool) for tests/cli/test_fleet.sh, its service
#        neither started nor left enabled, and groff-base and systemd for the manuals' and
#        the units' tests: groff -ww renders the pages, systemd-analyze verifies and scores
#        the units)
set -eu

want="build-essential pkg-config liblapacke-dev libcjson-dev libsqlite3-dev libmicrohttpd-dev libmosquitto-dev libfftw3-dev"
case "${1:-build}" in
  build) ;;
  check) want="$want libcmocka-dev curl sqlite3 chromium fonts-liberation mosquitto mosquitto-clients openssl prometheus groff-base systemd" ;;
  docs) ;;
  fuzz) want="$want clang libclang-rt-14-dev" ;;
  bench) want="$want curl influxdb wrk mosquitto mosquitto-clients" ;;
  *) echo "deps.sh: unknown target '$1' (build|check|docs|fuzz|bench)" >&2; exit 2 ;;
esac

missing=""
for p in $want; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing="$missing $p"
  fi
done
# the CLI tests and scripts/figures.sh parse JSON with python3; any python3 on PATH will do
case "${1:-build}" in check|docs|bench)
  if ! command -v python3 >/dev/null 2>&1; then missing="$missing python3"; fi ;;
esac
# the dashboard browser test (tests/web) runs node and npm; any on PATH will do
# (NodeSource's nodejs provides npm and conflicts with Debian's npm package)
if [ "${1:-build}" = check ] && { ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; }; then
  missing="$missing nodejs npm"
fi
# make check tests docs/prometheus's alerting rules with promtool (Debian's prometheus
# package provides it; any promtool on PATH will do)
if [ "${1:-build}" = check ] && ! command -v promtool >/dev/null 2>&1; then
  missing="$missing prometheus"
fi
# scripts/figures.sh plots with gnuplot; any gnuplot on PATH will do
if [ "${1:-build}" = docs ] && ! command -v gnuplot >/dev/null 2>&1; then
  missing="$missing gnuplot-nox"
fi
[ -z "$missing" ] && exit 0

if [ "$(id -u)" -ne 0 ]; then
  echo "deps.sh: missing Debian packages:$missing" >&2
  echo "deps.sh: run as root, or: sudo apt-get install -y$missing" >&2
  exit 1
fi
echo "deps.sh: installing$missing" >&2
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq >&2 || apt-get update >&2
# mosquitto's, influxdb's and prometheus's packages would start (and enable) their system-wide servers on
# ports 1883, 8086 and 9090: the tests and benchmarks start their own on free loopback ports, so no
# service is started during the install (policy-rc.d, honoured by invoke-rc.d and
# deb-systemd-invoke) nor left enabled after it
case " $missing " in *" mosquitto "* | *" influxdb "* | *" prometheus "*)
  if [ ! -e /usr/sbin/policy-rc.d ]; then
    printf '#!/bin/sh\n# deps.sh: no service starts while it installs packages\nexit 101\n' >/usr/sbin/policy-rc.d
    chmod 755 /usr/sbin/policy-rc.d
    trap 'rm -f /usr/sbin/policy-rc.d' EXIT
  fi ;;
esac
# shellcheck disable=SC2086
apt-get install -y -qq --no-install-recommends $missing >&2
for svc in mosquitto influxdb prometheus; do
  case " $missing " in *" $svc "*)
    if command -v systemctl >/dev/null 2>&1; then
      systemctl disable --now "$svc.service" >/dev/null 2>&1 || true
    elif command -v update-rc.d >/dev/null 2>&1; then
      update-rc.d "$svc" disable >/dev/null 2>&1 || true
    fi ;;
  esac
done
