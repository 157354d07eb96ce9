#!/usr/bin/env bash
# Batch scaling (issue 18, item 5): `straighten apply --model m.json` and `straighten correct` over
# folders of N copies of the example, N from 1 to 1,000: wall and CPU time, images per second and
# peak resident memory (`/usr/bin/time`), one process per run.
#
#     cargo build --release && benches/batch_scaling.sh [APPLY_COUNTS] [CORRECT_COUNTS]
#     benches/batch_scaling.sh "1 10 100 1000" "1 10 100"      (the defaults; "" runs none)
#     STRAIGHTEN_BIN=other/straighten benches/batch_scaling.sh ...   (another build)
#
# The copies are real files (straighten skips a second name of the same file), written once to a
# temporary folder that is removed at the end: about 1 MB an input and as much an output.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
bin=${STRAIGHTEN_BIN:-$root/target/release/straighten}
example=$root/examples/building.png
apply_counts=${1-1 10 100 1000}
correct_counts=${2-1 10 100}
[ -x "$bin" ] || { echo "no binary at $bin: cargo build --release first" >&2; exit 2; }
command -v /usr/bin/time > /dev/null || { echo "needs /usr/bin/time (apt-get install time)" >&2; exit 2; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$bin" estimate -q --json "$example" > "$work/m.json"
max=0
for n in $apply_counts $correct_counts; do [ "$n" -gt "$max" ] && max=$n; done
mkdir "$work/all"
for i in $(seq 1 "$max"); do cp "$example" "$work/all/$(printf 'img%05d.png' "$i")"; done
# The first N copies, as a folder of their own (hard links: straighten sees one name each).
folder() {
    local d=$work/in$1
    if [ ! -d "$d" ]; then
        mkdir "$d"
        find "$work/all" -name 'img*.png' | sort | head -n "$1" | while read -r f; do ln "$f" "$d/"; done
    fi
    echo "$d"
}
run() { # label count command...
    local label=$1 n=$2
    shift 2
    rm -rf "$work/out"
    /usr/bin/time -f "%e %U %S %M" -o "$work/t" "$@" -o "$work/out" > /dev/null
    read -r wall user sys rss < "$work/t"
    awk -v l="$label" -v n="$n" -v w="$wall" -v u="$user" -v s="$sys" -v r="$rss" \
        'BEGIN { printf "| %s | %d | %.2f s | %.2f s | %.1f | %.0f MB |\n", l, n, w, u + s, n / w, r / 1024 }'
}
echo "$("$bin" --version 2>/dev/null || echo straighten); $(nproc) cores; the example, 1072x712 RGB PNG"
echo
echo "| command | images | wall | CPU | images/s | peak RSS |"
echo "|---|---|---|---|---|---|"
for n in $apply_counts; do
    run "apply --model" "$n" "$bin" apply -q --framing same --model "$work/m.json" "$(folder "$n")"
done
for n in $correct_counts; do
    run "correct" "$n" "$bin" correct -q "$(folder "$n")"
done
