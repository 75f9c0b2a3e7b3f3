#!/bin/sh
# Checks that the layers hold (docs/architecture.md): each folder includes
# only the project folders and the third-party headers its layer may use.
# Prints every offending line and exits 1 if there is one.
set -u
cd "$(dirname "$0")/.." || exit 2

# folder: project folders it may include
allowed() {
    case "$1" in
    common) echo "common" ;;
    model) echo "common model" ;;
    control) echo "common model control" ;;
    storage) echo "common storage" ;;
    api) echo "common api" ;;
    ingest) echo "common ingest" ;;
    monitor) echo "common model monitor" ;;
    *) echo "*" ;; # daemon/ and cli/ wire the layers together
    esac
}
# folder: third-party headers it must not include
forbidden() {
    case "$1" in
    common | model | control) echo "sqlite3.h microhttpd.h mosquitto.h" ;;
    storage) echo "microhttpd.h cjson/cJSON.h mosquitto.h" ;;
    api) echo "sqlite3.h mosquitto.h" ;;
    ingest | monitor) echo "sqlite3.h microhttpd.h" ;;
    *) echo "" ;;
    esac
    # FFTW is monitor/'s alone (spectra): everyone else asks monitor/
    case "$1" in
    monitor) ;;
    *) echo "fftw3.h" ;;
    esac
}

bad=0 files=0
for dir in common model control storage api ingest monitor daemon cli; do
    [ -d "$dir" ] || continue
    ok=$(allowed "$dir")
    no=$(forbidden "$dir")
    for f in "$dir"/*.c "$dir"/*.h; do
        [ -f "$f" ] || continue
        files=$((files + 1))
        # project includes: "folder/name.h"
        for inc in $(sed -n 's|^[[:space:]]*#[[:space:]]*include[[:space:]]*"\([a-z_]*\)/[^"]*".*|\1|p' "$f" | sort -u); do
            [ "$ok" = "*" ] && continue
            case " $ok " in *" $inc "*) ;; *)
                echo "layers: $f includes $inc/ ($dir/ may include: $ok)"; bad=$((bad + 1)) ;;
            esac
        done
        for h in $no; do
            if grep -qE "^[[:space:]]*#[[:space:]]*include[[:space:]]*<$h>" "$f"; then
                echo "layers: $f includes <$h>, which $dir/ must not use"; bad=$((bad + 1))
            fi
        done
    done
done
if [ "$bad" -gt 0 ]; then
    echo "layers: $bad violation(s) in $files files"
    exit 1
fi
echo "layers: $files files, every include within its layer"
