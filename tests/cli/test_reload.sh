#!/bin/sh
# SIGHUP reload against the real torsiond (docs/operations.md, "Reload"): a new
# token file replaces the old tokens (the old one refused, the new accepted)
# while an open event stream stays open; a refused token file or a refused
# configuration file keeps what is in force and the log says why; a changed
# key that only a start applies is named; alarm definitions changed, added and
# dropped are in force at once, and so are the site's limits on the damping setpoints.
set -u
. "$(dirname "$0")/lib.sh"
D=${TORSIOND:-build/torsiond}
OLD=old-secret-token-0123 NEW=new-secret-token-4567
printf 'ops %s rw\n' "$OLD" >"$tmp/tokens"
chmod 600 "$tmp/tokens"
conf() { # conf [extra lines]: the configuration file
    printf 'db = %s/t.db\ntoken_file = %s/tokens\nspeed = 4\n%s' "$tmp" "$tmp" "${1:-}" >"$tmp/c.conf"
}
# the site's damping limits are checked against the plant before anything starts
printf 'damping_max_Nspm = 900000\n' >"$tmp/bad.conf"
expect 2 "damping_max_Nspm: 900000 is outside the plant's actuator range [0, 5000]" \
    "$D" --config "$tmp/bad.conf" --check-config --port 0 --db "$tmp/x.db"
printf 'damping_min_Nspm = 3000\ndamping_max_Nspm = 2000\n' >"$tmp/bad.conf"
expect 2 "damping_min_Nspm: 3000 is above damping_max_Nspm 2000" \
    "$D" --config "$tmp/bad.conf" --check-config --port 0 --db "$tmp/x.db"
[ ! -e "$tmp/x.db" ] && ok || bad "--check-config with bad limits wrote $tmp/x.db"
conf
"$D" --config "$tmp/c.conf" --port 0 2>"$tmp/log" &
pid=$!
if ! wait_ready "$tmp/log"; then bad "daemon did not become ready: $not_ready"; finish; exit 1; fi

put() { # put WANT TOKEN
    got=$(curl -s -o "$tmp/body" -w '%{http_code}' --max-time 5 -X PUT "$base/api/v1/setpoints" \
        -H "Authorization: Bearer $2" -d '{"damping_mode":"semi-active"}')
    [ "$got" = "$1" ] && ok || bad "PUT with token ${2%%-*}... -> $got, want $1: $(head -c 200 "$tmp/body")"
}
# waits (at most 5 s) for the n-th log line containing TEXT
logged() { # logged TEXT N
    for _ in $(seq 100); do
        [ "$(grep -cF -- "$1" "$tmp/log")" -ge "$2" ] && { ok; return 0; }
        sleep 0.05
    done
    bad "log lacks '$1' (x$2): $(tail -3 "$tmp/log")"
    return 1
}
stream_size() { wc -c <"$tmp/sse" | tr -d ' '; }

curl -sN --max-time 30 "$base/api/v1/stream" >"$tmp/sse" 2>/dev/null &
spid=$!
put 200 "$OLD"

# a new token file: the old token refused, the new one accepted, the stream still open
printf 'ops %s rw\n' "$NEW" >"$tmp/tokens.new"
chmod 600 "$tmp/tokens.new"
mv "$tmp/tokens.new" "$tmp/tokens"
kill -HUP "$pid"
logged "reload: 1 token(s) from $tmp/tokens" 1
put 401 "$OLD"
grep -qF "unknown token" "$tmp/body" && ok || bad "old token: $(cat "$tmp/body")"
put 200 "$NEW"
s1=$(stream_size); sleep 0.5; s2=$(stream_size)
kill -0 "$spid" 2>/dev/null && [ "$s2" -gt "$s1" ] && ok || bad "the event stream did not survive the reload ($s1 -> $s2 bytes)"
kill -0 "$pid" 2>/dev/null && ok || bad "torsiond exited on SIGHUP"

# a token file others may read: refused, the tokens in force kept
chmod 644 "$tmp/tokens"
kill -HUP "$pid"
logged "the tokens in force are kept" 1
grep -F "too open" "$tmp/log" | grep -qF "reload:" && ok || bad "the refusal does not say why: $(tail -2 "$tmp/log")"
put 200 "$NEW"
chmod 600 "$tmp/tokens"

# a configuration file that is refused changes nothing
printf 'port = 80x\n' >>"$tmp/c.conf"
kill -HUP "$pid"
logged "port: expected a whole number" 1
logged "nothing changed" 1
put 200 "$NEW"

# a key only a start applies is named; the token file is still reloaded
conf 'retention_raw_s = 3600
'
kill -HUP "$pid"
logged "changed, applied at the next start: retention_raw_s" 1
logged "reload: 1 token(s) from $tmp/tokens" 2
put 200 "$NEW"
s1=$(stream_size); sleep 0.3; s2=$(stream_size)
[ "$s2" -gt "$s1" ] && ok || bad "the event stream stopped after the reloads"

# alarm thresholds: a changed definition, a new one and a dropped default, in force at once
thr() { # thr ID: the threshold of alarm ID in GET /api/v1/alarms/config ("none" if absent)
    curl -s --max-time 5 "$base/api/v1/alarms/config" | python3 -c "
import json, sys
d = json.load(sys.stdin)
a = [x for x in d['alarms'] if x['id'] == '$1']
print(a[0]['threshold'] if a else 'none')"
}
[ "$(thr shaft_in_pp_high)" = 3.0 ] || [ "$(thr shaft_in_pp_high)" = 3 ] && ok || bad "default threshold: $(thr shaft_in_pp_high)"
conf 'retention_raw_s = 3600
alarm.shaft_in_pp_high = quantity=shaft_in_pp threshold=4.5 unit=Mn severity=warning deadband=0.5 on_delay_s=2 off_delay_s=5
alarm.shaft_in_rms_extra = quantity=shaft_in_rms threshold=9 unit=Mn severity=critical
alarm.speed_low = off
'
kill -HUP "$pid"
logged "alarm definition(s)" 1
t=$(thr shaft_in_pp_high); [ "$t" = 4.5 ] && ok || bad "reloaded threshold: $t, want 4.5"
t=$(thr shaft_in_rms_extra); [ "$t" = 9 ] || [ "$t" = 9.0 ] && ok || bad "added alarm: $t"
t=$(thr speed_low); [ "$t" = none ] && ok || bad "dropped alarm still there: $t"
# a bad alarm entry: the file is refused as a whole, the alarms in force kept
conf 'alarm.shaft_in_pp_high = quantity=nope threshold=1
'
kill -HUP "$pid"
logged "nothing changed" 2
t=$(thr shaft_in_pp_high); [ "$t" = 4.5 ] && ok || bad "after a refused reload: $t, want 4.5"

# the site's setpoint limits: a narrower damping range bounds later PUTs at once, the
# schema route shows it; one outside the plant's actuator range is refused and the old kept
putc() { # putc WANT C: a constant-damping PUT of C N s/m with the new token
    got=$(curl -s -o "$tmp/body" -w '%{http_code}' --max-time 5 -X PUT "$base/api/v1/setpoints" \
        -H "Authorization: Bearer $NEW" -d "{\"damping_mode\":\"constant\",\"damping_Nspm\":$2}")
    [ "$got" = "$1" ] && ok || bad "PUT damping_Nspm $2 -> $got, want $1: $(head -c 200 "$tmp/body")"
}
putc 200 2500
conf 'retention_raw_s = 3600
damping_max_Nspm = 2000
'
kill -HUP "$pid"
logged "alarm definition(s)" 3
putc 400 2500
grep -qF "setpoints.damping_Nspm: must be in [0, 2000], got 2500" "$tmp/body" && ok || bad "site limit message: $(cat "$tmp/body")"
putc 200 1500
curl -s --max-time 5 "$base/api/v1/setpoints/schema" | grep -q '"maximum":2000' && ok || bad "schema lacks the site limit: $(curl -s "$base/api/v1/setpoints/schema" | head -c 300)"
conf 'retention_raw_s = 3600
damping_max_Nspm = 900000
'
kill -HUP "$pid"
logged "damping_max_Nspm: 900000 is outside the plant's actuator range" 1
logged "the setpoint limits in force are kept" 1
putc 400 2500

kill "$spid" 2>/dev/null; wait "$spid" 2>/dev/null
kill -TERM "$pid"; wait "$pid"; rc=$?
[ "$rc" -eq 0 ] && ok || bad "torsiond exited $rc after SIGTERM: $(tail -3 "$tmp/log")"
finish
