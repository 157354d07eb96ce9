#!/usr/bin/env bash
# The interop suite: every export loaded by the other tool's own code (OpenCV, pycolmap,
# lensfunpy, OpenEXR, Hugin's nona), both directions against straighten's model; and the JPEGs
# and TIFFs straighten writes read by libjpeg and libtiff (OpenCV, Pillow).
#   tests/interop/run.sh            (after cargo build --release; as root it installs hugin-tools)
# The Python packages go into a virtual environment under target/ (STRAIGHTEN_INTEROP_VENV).
set -euo pipefail
cd "$(dirname "$0")/../.."
if ! command -v nona >/dev/null || ! command -v ffmpeg >/dev/null; then
    if [ "$(id -u)" = 0 ]; then
        DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends hugin-tools ffmpeg python3-venv
    else
        echo "interop: nona and ffmpeg (apt-get install hugin-tools ffmpeg) are needed" >&2
        exit 1
    fi
fi
venv=${STRAIGHTEN_INTEROP_VENV:-target/interop-venv}
[ -x "$venv/bin/python" ] || python3 -m venv "$venv"
"$venv/bin/pip" install --quiet --disable-pip-version-check -r tests/interop/requirements.txt
test -x target/release/straighten || cargo build --release
exec "$venv/bin/python" -m pytest -q -p no:cacheprovider tests/interop "$@"
