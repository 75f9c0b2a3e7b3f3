#!/bin/sh
# make run's setting up: the token file it creates (mode 0600, the daemon's format, random,
# kept when present), the daemon accepting that token for a write, make run's PORT= and
# DB=, and the warning of a daemon started without tokens (reads open, writes 401).
set -u
. "$(dirname "$0")/lib.sh"
D=${TORSIOND:-build/torsiond}
f="$tmp/var/tokens"

sh scripts/run-tokens.sh "$f" 8123 >"$tmp/out" 2>"$tmp/err" && ok || bad "run-tokens.sh: $(cat "$tmp/err")"
[ "$(stat -c %a "$f")" = 600 ] && ok || bad "token file mode $(stat -c %a "$f"), want 600"
# one line NAME TOKEN rw besides the comment, the token 48 hex characters
[ "$(grep -v '^#' "$f" | grep -cE '^local [0-9a-f]{48} rw$')" = 1 ] && [ "$(grep -vc '^#' "$f")" = 1 ] &&
    ok || bad "token file format: $(cat "$f")"
tok=$(awk '$3 == "rw" {print $2; exit}' "$f")
grep -qF "curl -X PUT -H \"Authorization: Bearer" "$tmp/out" && grep -qF "http://127.0.0.1:8123/api/v1/setpoints" "$tmp/out" &&
    ok || bad "run-tokens.sh does not say how to use the token: $(cat "$tmp/out")"
# a second run keeps the file; another file gets another token
cp "$f" "$tmp/before"
sh scripts/run-tokens.sh "$f" 8123 >"$tmp/out" 2>&1 && cmp -s "$f" "$tmp/before" && ok || bad "run-tokens.sh changed an existing file"
grep -qF "using the tokens in $f" "$tmp/out" && ok || bad "second run: $(cat "$tmp/out")"
sh scripts/run-tokens.sh "$tmp/other/tokens" >/dev/null 2>&1
[ "$(awk '$3 == "rw" {print $2}' "$tmp/other/tokens")" != "$tok" ] && ok || bad "two token files with one token"
ls "$tmp/var" | grep -q tmp && bad "a temporary file was left: $(ls "$tmp/var")" || ok

# make run passes PORT= and DB= and the token file to the daemon (dry run: nothing starts)
make -n --no-print-directory run PORT=8123 DB="$tmp/d/t.db" 2>/dev/null | grep -F "torsiond --db $tmp/d/t.db --port 8123 --token-file var/tokens" >/dev/null &&
    ok || bad "make -n run PORT= DB=: $(make -n --no-print-directory run PORT=8123 DB="$tmp/d/t.db" 2>&1 | grep torsiond | tail -2)"

# the daemon takes the file: the token writes, no token is 401
"$D" --port 0 --db "$tmp/a.db" --token-file "$f" 2>"$tmp/log" &
pid=$!
if wait_ready "$tmp/log"; then
    code=$(curl -s -o "$tmp/body" -w '%{http_code}' -X PUT -H "Authorization: Bearer $tok" -d '{"damping_mode":"constant"}' "$base/api/v1/setpoints")
    [ "$code" = 200 ] && ok || bad "PUT with make run's token -> $code: $(cat "$tmp/body")"
    code=$(curl -s -o /dev/null -w '%{http_code}' -X PUT -d '{"damping_mode":"off"}' "$base/api/v1/setpoints")
    [ "$code" = 401 ] && ok || bad "PUT without a token -> $code, want 401"
    grep -q "no token_file" "$tmp/log" && bad "warned of no tokens with a token file" || ok
else
    bad "daemon with make run's tokens did not start: $not_ready"
fi
kill -TERM "$pid"; wait "$pid"

# no token file: one warning at start, reads open, writes 401 naming the reason
"$D" --port 0 --db "$tmp/b.db" 2>"$tmp/log" &
pid=$!
if wait_ready "$tmp/log"; then
    [ "$(grep -c 'api: no token_file: every write is refused (401)' "$tmp/log")" = 1 ] && ok || bad "no-token warning: $(cat "$tmp/log")"
    code=$(curl -s -o /dev/null -w '%{http_code}' "$base/api/v1/setpoints")
    [ "$code" = 200 ] && ok || bad "read without tokens -> $code, want 200"
    code=$(curl -s -o "$tmp/body" -w '%{http_code}' -X PUT -H "Authorization: Bearer $tok" -d '{"damping_mode":"off"}' "$base/api/v1/setpoints")
    [ "$code" = 401 ] && grep -qF "no tokens are configured (token_file)" "$tmp/body" && ok || bad "write without tokens -> $code: $(cat "$tmp/body")"
else
    bad "daemon without tokens did not start: $not_ready"
fi
kill -TERM "$pid"; wait "$pid"
finish
