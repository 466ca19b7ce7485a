#!/usr/bin/env bash
# Whole-process detection time on the same files (BENCHMARKS.md, "Detection"): `lps detect`
# with the camera file against the OpenCV pipeline of `opencv_detect_bench.py` in Python
# (threshold, connected components with stats, contours and ellipse fits), each on one core
# (`taskset -c 0`), best of three runs. The files: COUNT frames of the real-light test set
# (768×576 PGM: ramps, vignetting, lamps and spots, 1–3 robots), written by the example
# `real_light_frames` into DIR.
#
#     tools/detect_vs_opencv.sh [COUNT] [DIR]      (defaults: 300, target/real-light-frames)
#
# Needs python3 with OpenCV (pip install opencv-python-headless) and util-linux's taskset.
set -euo pipefail
cd "$(dirname "$0")/.."
count="${1:-300}"
dir="${2:-target/real-light-frames}"
cargo build -q --release -p deploy --bin lps
cargo run -q --release -p edge --example real_light_frames -- "$dir" "$count" >/dev/null
frames=("$dir"/frame*.pgm)
frames=("${frames[@]:0:$count}")

# Seconds of the fastest of three runs of the command.
best_of_three() {
  local best=""
  for _ in 1 2 3; do
    local t0 t1
    t0=$(date +%s.%N)
    "$@" >/dev/null
    t1=$(date +%s.%N)
    best=$(python3 -c "import sys; a=float(sys.argv[1])-float(sys.argv[2]); b=sys.argv[3]; print(a if b=='' else min(a, float(b)))" "$t1" "$t0" "$best")
  done
  echo "$best"
}

lps=$(best_of_three taskset -c 0 target/release/lps detect --beacons "$dir/beacons.json" \
  --camera "$dir/C1.json" "${frames[@]}")
opencv=$(best_of_three taskset -c 0 python3 tools/opencv_detect_files.py "${frames[@]}")
python3 - "$lps" "$opencv" "${#frames[@]}" <<'PY'
import sys
lps, cv, n = float(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
print(f"{n} frames: lps detect {lps:.3f} s ({lps / n * 1e3:.2f} ms a frame), "
      f"OpenCV pipeline {cv:.3f} s ({cv / n * 1e3:.2f} ms a frame): lps takes {lps / cv:.2f} of OpenCV's time")
PY
