#!/bin/sh
# make run's token file: scripts/run-tokens.sh FILE PORT creates FILE, if it is missing, with
# one random rw token (24 bytes of /dev/urandom as 48 hex characters) in the format torsiond
# reads (NAME TOKEN ROLE, api/auth.h; mode 0600, docs/operations.md "Token file"), then says
# how to use it. An existing FILE is left as it is. Exit 1 when FILE cannot be written.
set -eu
f=${1:?usage: run-tokens.sh FILE PORT}
port=${2:-8080}
if [ ! -e "$f" ]; then
    mkdir -p "$(dirname "$f")"
    tok=$(od -An -tx1 -N24 /dev/urandom | tr -d ' \n')
    [ ${#tok} -eq 48 ] || { echo "run-tokens.sh: could not read /dev/urandom" >&2; exit 1; }
    tmp="$f.tmp.$$"
    # created 0600 from the start (umask), renamed into place: never readable by others,
    # never half written
    (umask 077 && printf '# NAME TOKEN ROLE (docs/operations.md, "Token file"); made by make run\nlocal %s rw\n' "$tok" >"$tmp")
    chmod 600 "$tmp"
    mv "$tmp" "$f"
    echo "torsiond: created $f with the rw token 'local': $tok"
    echo "torsiond:   paste it into the dashboard's Setpoints > Bearer token to change setpoints"
else
    echo "torsiond: using the tokens in $f (show the rw one: awk '\$3 == \"rw\" {print \$2; exit}' $f)"
fi
echo "torsiond: a write from the shell:"
echo "  curl -X PUT -H \"Authorization: Bearer \$(awk '\$3 == \"rw\" {print \$2; exit}' $f)\" \\"
echo "       -d '{\"damping_mode\": \"constant\", \"damping_Nspm\": 1125}' http://127.0.0.1:$port/api/v1/setpoints"
