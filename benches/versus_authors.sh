#!/usr/bin/env bash
# End to end against the authors' program (issue 18, item 5): `straighten correct` on the example
# side by side with the IPOL 2016.130 program on the same image, interleaved runs, wall and CPU
# time (to the microsecond, `benches/common/rusage.py`) and peak RSS, medians and the ratios.
#
#     cargo build --release && benches/versus_authors.sh AUTHORS_BIN [RUNS] [OTHER_STRAIGHTEN]
#
# AUTHORS_BIN is the authors' `lens_distortion_correction_2p_iterative_optimization`, which you
# build yourself from their published source (alicevision/LensDistortionFromLines, commit
# "Official IPOL source code", its own Makefile): nothing here builds, fetches or ships it. It is
# run with the parameters of the IPOL demo (the division model, the paper's defaults).
# OTHER_STRAIGHTEN, when given, is a second build run in the same interleaving (a baseline).
# STRAIGHTEN_BIN names the build to measure (default target/release/straighten).
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 1 ] || { echo "usage: benches/versus_authors.sh AUTHORS_BIN [RUNS] [OTHER_STRAIGHTEN]" >&2; exit 2; }
authors=$1
runs=${2:-8}
other=${3:-}
bin=${STRAIGHTEN_BIN:-target/release/straighten}
[ -x "$authors" ] || { echo "no authors' program at $authors" >&2; exit 2; }
[ -x "$bin" ] || { echo "no binary at $bin: cargo build --release first" >&2; exit 2; }
[ -z "$other" ] || [ -x "$other" ] || { echo "no binary at $other" >&2; exit 2; }
command -v python3 > /dev/null || { echo "needs python3 (for benches/common/rusage.py)" >&2; exit 2; }
rusage=$(realpath benches/common/rusage.py)
authors=$(realpath "$authors")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cp examples/building.png "$work/b.png"
: > "$work/times"
timed() { # label command...
    local label=$1
    shift
    python3 "$rusage" "$work/times" "$label" "$@"
}
for _ in $(seq 1 "$runs"); do
    (cd "$work" && timed authors "$authors" b.png c.png h.png o.png 0.8 0.0 3.0 3.0 10.0 div True p.txt)
    timed straighten "$bin" correct -q --force "$work/b.png" -o "$work/ours"
    [ -z "$other" ] || timed other "$other" correct -q --force "$work/b.png" -o "$work/other"
done
# Every run is timed, so a program that failed would look fast: both must have written an image.
[ -s "$work/c.png" ] || { echo "the authors' program wrote no corrected image (c.png)" >&2; exit 1; }
[ -s "$work/ours/b_corrected.png" ] || { echo "straighten wrote no corrected image" >&2; exit 1; }
echo "$("$bin" --version); $(nproc) cores; $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); $runs interleaved runs of each"
echo
echo "| program | wall median (range) | CPU median (range) | peak RSS | against the authors (wall / CPU) |"
echo "|---|---|---|---|---|"
awk -f benches/common/median.awk -f <(cat <<'AWK'
    { wall[$1] = wall[$1] " " $2; cpu[$1] = cpu[$1] " " ($3 + $4); if ($5 > rss[$1]) rss[$1] = $5 }
    END {
        aw = median(wall["authors"]); ac = median(cpu["authors"])
        split("authors straighten other", order, " ")
        for (k = 1; k <= 3; k++) {
            p = order[k]
            if (!(p in wall)) continue
            w = median(wall[p]); wl = lo; wh = hi
            c = median(cpu[p]); cl = lo; ch = hi
            ratio = p == "authors" ? "" : sprintf("%.1fx / %.1fx", aw / w, ac / c)
            printf "| %s | %.3f s (%.2f-%.2f) | %.3f s (%.2f-%.2f) | %.0f MB | %s |\n", p, w, wl, wh, c, cl, ch, rss[p] / 1024, ratio
        }
    }
AWK
) "$work/times"
