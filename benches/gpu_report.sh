#!/usr/bin/env bash
# The GPU half of the bench report (issue 18, item 5): `straighten correct -v --timings` on the
# example and on the scaling scene at 0.25–24 MP on a real GPU, with every stage where `auto`
# puts it (the kernels on a GPU): the estimate's time per megapixel (gradient, Canny, cleaning,
# the first Hough call and the optimisation) and the remap kernel's effective bandwidth, medians
# of RUNS runs. Also runs on a CPU adapter (lavapipe), where it measures the native paths.
#
#     cargo build --release --bin straighten --example scaling_scene && benches/gpu_report.sh [RUNS]
#
# STRAIGHTEN_BIN and SCENES_BIN name other builds of the two programs (on a machine without the
# toolchain: copies of target/release/straighten and target/release/examples/scaling_scene);
# BACKEND picks the wgpu backend (default vulkan); STRAIGHTEN_ARGS adds options to every run (on
# lavapipe, `--remap gpu --gradient gpu` times those kernels there). The remap's bandwidth counts the bytes it must
# move at least: every input pixel read once and every output pixel written once, as the words
# of the kernels' buffers (4 bytes a pixel at 8 bits), over the kernels' GPU time (timestamp
# queries); compare it with the card's memory bandwidth (about 2.0 TB/s on an H100 PCIe,
# 3.35 TB/s on an H100 SXM, 4.8 TB/s on an H200).
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-3}
bin=${STRAIGHTEN_BIN:-target/release/straighten}
scenes=${SCENES_BIN:-target/release/examples/scaling_scene}
backend=${BACKEND:-vulkan}
read -r -a args <<< "${STRAIGHTEN_ARGS:-}"
[ -x "$bin" ] || { echo "no binary at $bin: cargo build --release first" >&2; exit 2; }
[ -x "$scenes" ] || { echo "no $scenes: cargo build --release --example scaling_scene first" >&2; exit 2; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cp examples/building.png "$work/building.png"
{ echo "$work/building.png 1072x712"; "$scenes" "$work"; } > "$work/pictures"
adapter=$("$bin" estimate -v --backend "$backend" "$work/building.png" 2>&1 | grep 'adapter' | head -n 1 || true)
echo "$("$bin" --version); $(nproc) cores; ${adapter:-no adapter line}"
command -v nvidia-smi > /dev/null && nvidia-smi --query-gpu=name,memory.total,clocks.max.memory,driver_version --format=csv,noheader
: > "$work/times"
for _ in $(seq 1 "$runs"); do
    while read -r path size; do
        printed=$("$bin" correct -v --timings --force --backend "$backend" "${args[@]}" "$path" -o "$work/out" < /dev/null 2>&1) ||
            { echo "$printed" >&2; echo "straighten failed on $path" >&2; exit 1; }
        line=$(grep -m1 'decode .* ms, gradient' <<< "$printed")
        echo "$(basename "$path" .png) $size $line" >> "$work/times"
    done < "$work/pictures"
done
echo
echo "| picture | pixels | estimate (median) | estimate per MP | first Hough | optimisation | remap kernel | remap GB/s |"
echo "|---|---|---|---|---|---|---|---|"
awk -f benches/common/median.awk -f <(cat <<'AWK'
    # The number after `key` in the line (the first match), or -1.
    function after(key,    i) { i = index($0, key); if (!i) return -1; return substr($0, i + length(key)) + 0 }
    {
        p = $1; split($2, wh, "x"); px[p] = wh[1] * wh[2]; dim[p] = $2
        if (!(p in seen)) { seen[p] = 1; order[++n] = p }
        est = after("gradient ") + after("canny ") + after("cleaning ") + after("first hough ") + after("optimisation ")
        e[p] = e[p] " " est; h[p] = h[p] " " after("first hough "); o[p] = o[p] " " after("optimisation ")
        # The correction stage's kernels: the last "(kernels" of the line, after "correct".
        c = substr($0, index($0, "correct "))
        k[p] = k[p] " " (index(c, "(kernels ") ? substr(c, index(c, "(kernels ") + 9) + 0 : -1)
    }
    END {
        for (i = 1; i <= n; i++) {
            p = order[i]; mp = px[p] / 1e6
            em = median(e[p]); km = median(k[p])
            # At 8 bits the kernels move 4 bytes a pixel in and out (the output is the input's size
            # with the default framing).
            gbs = km > 0 ? sprintf("%.3g", 2 * 4 * px[p] / (km / 1e3) / 1e9) : "—"
            kms = km > 0 ? sprintf("%.2f ms", km) : "— (native)"
            printf "| %s (%s) | %.2f MP | %.1f ms | %.1f ms | %.1f ms | %.1f ms | %s | %s |\n", p, dim[p], mp, em, em / mp, median(h[p]), median(o[p]), kms, gbs
        }
    }
AWK
) "$work/times"
