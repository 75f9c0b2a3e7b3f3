#!/bin/sh
# Writes a C file defining `const char NAME[]` with the bytes of FILE and a NUL.
# Usage: scripts/embed.sh NAME FILE
set -eu
name=$1; file=$2
printf '/* generated from %s by scripts/embed.sh; do not edit */\n' "$file"
printf 'const char %s[] = {\n' "$name"
od -An -v -tx1 "$file" | sed -e 's/  */ /g' -e 's/^ //' -e '/^$/d' -e 's/\([0-9a-f][0-9a-f]\)/0x\1,/g'
printf '0x00 };\n'
