#!/usr/bin/env bash
# Side-by-side speed comparison of catena-perception with OpenCV on the same images and the
# same templates, single thread, in one run:
#   registration of a frame pair  vs  cv2.phaseCorrelate (with the same apodised window),
#   template matching (all templates, strongest location each)  vs  cv2.matchTemplate
#   TM_CCOEFF_NORMED + cv2.minMaxLoc for every template.
# It builds its own Python virtual environment (opencv-python-headless + numpy from PyPI) in
# target/opencv-venv (override with CATENA_OPENCV_VENV), exports the inputs and the Rust
# timings with the `opencv_export` bench binary into a temporary directory, then prints one
# table. Usage: benches/opencv/run.sh [--runs N] [--json]
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/../.." && pwd)"
VENV="${CATENA_OPENCV_VENV:-$ROOT/target/opencv-venv}"
RUNS=50
PYARGS=()
while [ $# -gt 0 ]; do
    case "$1" in
        --runs) RUNS="${2:?--runs needs a number}"; shift 2 ;;
        --json) PYARGS+=(--json); shift ;;
        *) echo "run.sh: unknown argument '$1' (use --runs N, --json)" >&2; exit 2 ;;
    esac
done
if [ ! -x "$VENV/bin/python" ] || ! "$VENV/bin/python" -c "import cv2, numpy" 2>/dev/null; then
    echo "run.sh: creating the Python environment in $VENV" >&2
    python3 -m venv "$VENV"
    "$VENV/bin/python" -m pip install --quiet --upgrade pip
    "$VENV/bin/python" -m pip install --quiet opencv-python-headless numpy
fi
OUT="$(mktemp -d "${TMPDIR:-/tmp}/catena-opencv.XXXXXX")"
trap 'rm -rf "$OUT"' EXIT
(cd "$ROOT" && cargo bench -q -p catena-perception --bench opencv_export -- --out "$OUT" --runs "$RUNS")
OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 "$VENV/bin/python" "$HERE/compare.py" "$OUT" --runs "$RUNS" "${PYARGS[@]}"
