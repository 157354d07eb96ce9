#!/usr/bin/env bash
# Scaling in pixels (issue 18, item 5): `straighten correct` end to end on the benches' scaling
# scene (`benches/common/scene.rs`, written by `examples/scaling_scene.rs`) at 0.25–24 megapixels
# and at 24 MP in RGB: wall and CPU time, peak RSS (`/usr/bin/time`), medians of RUNS interleaved
# runs, and the least-squares line of time against megapixels with its R² (grey sizes).
#
#     cargo build --release --bin straighten --example scaling_scene && benches/pixel_scaling.sh [RUNS]
#     STRAIGHTEN_BIN=other/straighten benches/pixel_scaling.sh ...   (another build)
#
# The scene's edge points grow with the side of the picture, not its area, so the Hough stages
# cost less per pixel as the picture grows; every other stage is linear in pixels.
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-3}
bin=${STRAIGHTEN_BIN:-target/release/straighten}
scenes=target/release/examples/scaling_scene
[ -x "$bin" ] || { echo "no binary at $bin: cargo build --release first" >&2; exit 2; }
[ -x "$scenes" ] || { echo "no $scenes: cargo build --release --example scaling_scene first" >&2; exit 2; }
command -v /usr/bin/time > /dev/null || { echo "needs /usr/bin/time (apt-get install time)" >&2; exit 2; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# One line a picture: its path and WxH.
"$scenes" "$work" > "$work/scenes"
: > "$work/times"
for _ in $(seq 1 "$runs"); do
    while read -r path size; do
        n=$(basename "$path" .png)
        /usr/bin/time -f "$n $size %e %U %S %M" -a -o "$work/times" "$bin" correct -q --force "$path" -o "$work/out" < /dev/null > /dev/null
    done < "$work/scenes"
done
echo "$("$bin" --version); $(nproc) cores; $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); $runs runs of each"
echo
echo "| picture | pixels | wall (median) | CPU (median) | peak RSS |"
echo "|---|---|---|---|---|"
awk -f benches/common/median.awk -f <(cat <<'AWK'
    { split($2, wh, "x"); mp[$1] = wh[1] * wh[2] / 1e6; dim[$1] = $2
      wall[$1] = wall[$1] " " $3; cpu[$1] = cpu[$1] " " ($4 + $5); if ($6 > rss[$1]) rss[$1] = $6
      if (!($1 in seen)) { seen[$1] = 1; order[++n] = $1 } }
    function fit(what,    i, p, x, y, m, sx, sy, sxx, sxy, b, a, ss, st) {
        m = 0; sx = sy = sxx = sxy = 0
        for (i = 1; i <= n; i++) {
            p = order[i]; if (p ~ /rgb/) continue
            x = mp[p]; y = what == "wall" ? median(wall[p]) : median(cpu[p])
            X[++m] = x; Y[m] = y; sx += x; sy += y; sxx += x * x; sxy += x * y
        }
        b = (m * sxy - sx * sy) / (m * sxx - sx * sx); a = (sy - b * sx) / m
        ss = st = 0
        for (i = 1; i <= m; i++) { ss += (Y[i] - a - b * X[i]) ^ 2; st += (Y[i] - sy / m) ^ 2 }
        printf "%s: %.4f s per megapixel + %.3f s, R² = %.4f\n", what, b, a, 1 - ss / st
    }
    END {
        for (i = 1; i <= n; i++) {
            p = order[i]
            printf "| %s (%s) | %.2f MP | %.3f s | %.3f s | %.0f MB |\n", p, dim[p], mp[p], median(wall[p]), median(cpu[p]), rss[p] / 1024
        }
        print ""
        print "Least squares over the grey sizes:"
        fit("wall"); fit("CPU")
    }
AWK
) "$work/times"
