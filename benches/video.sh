#!/usr/bin/env bash
# Video bench (issue 21, item 4): a 1080p clip corrected end to end by `straighten apply`, side by
# side with ffmpeg's own `remap` filter run with the maps of `--export ffmpeg` on the same clip,
# the same encoder settings (libx264, CRF 18, preset medium, yuv420p), interleaved repetitions.
#
#     cargo build --release && benches/video.sh [SECONDS] [REPEATS]
#     STRAIGHTEN_BIN=other/straighten benches/video.sh ...   (another build, side by side)
#     STRAIGHTEN_ARGS="--interpolation nearest" benches/video.sh ...   (options of straighten's apply:
#         nearest picks the pixels ffmpeg's remap picks, like for like)
#
# The clip is the example photo scaled to 1920x1080 and slowly panned (so that every frame
# differs), SECONDS long (default 10) at 30 frames/s, with a tone as its audio. Prints each run's
# wall time and frames/s, and the ratio.
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-10}
reps=${2:-3}
bin=${STRAIGHTEN_BIN:-target/release/straighten}
read -r -a args <<< "${STRAIGHTEN_ARGS:-}"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
ffmpeg -v error -nostdin -loop 1 -i examples/building.png -f lavfi -i "sine=frequency=440:sample_rate=48000" \
    -filter_complex "[0:v]scale=2112:1188,crop=1920:1080:'96+80*sin(t/3)':'54+40*cos(t/3)'[v]" -map "[v]" -map 1:a \
    -t "$secs" -r 30 -c:v libx264 -crf 16 -preset fast -pix_fmt yuv420p -c:a aac -shortest "$work/clip.mp4"
frames=$(ffprobe -v error -select_streams v:0 -count_packets -show_entries stream=nb_read_packets -of csv=p=0 "$work/clip.mp4")
# The model: estimated once from the clip itself (not timed).
"$bin" estimate -q --json --sample-frames 8 "$work/clip.mp4" > "$work/m.json"
"$bin" export --to ffmpeg -q -o "$work" "$work/m.json"
echo "clip: 1920x1080, $frames frames at 30/s; $(nproc) cores; $("$bin" estimate -v "$work/clip.mp4" --sample-frames 1 2>&1 | grep -m1 -i adapter || true)"
t() { local start; start=$(date +%s.%N); "$@" > /dev/null 2>&1; awk -v a="$start" -v b="$(date +%s.%N)" 'BEGIN { print b - a }'; }
for r in $(seq "$reps"); do
    rm -rf "$work/out" "$work/ff.mp4"
    a=$(t "$bin" apply -q "${args[@]}" --model "$work/m.json" "$work/clip.mp4" -o "$work/out" --force)
    b=$(t ffmpeg -v error -nostdin -y -i "$work/clip.mp4" -i "$work/m_ffmpeg_xmap.pgm" -i "$work/m_ffmpeg_ymap.pgm" \
        -filter_complex "[0:v][1:v][2:v]remap=fill=black[v]" -map "[v]" -map 0:a -c:a copy \
        -c:v libx264 -crf 18 -preset medium -pix_fmt yuv420p "$work/ff.mp4")
    sa=$(find "$work/out" -type f -name '*.mp4' -printf '%s') sb=$(stat -c %s "$work/ff.mp4")
    awk -v r="$r" -v a="$a" -v b="$b" -v n="$frames" -v sa="$sa" -v sb="$sb" 'BEGIN {
        printf "run %d: straighten apply %.2f s (%.1f frames/s, %.1f MB) | ffmpeg remap %.2f s (%.1f frames/s, %.1f MB) | straighten %.2fx ffmpeg'"'"'s frames/s\n", r, a, n / a, sa / 1e6, b, n / b, sb / 1e6, b / a }'
done
