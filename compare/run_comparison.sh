#!/usr/bin/env bash
# Reproduces every figure of docs/comparison.md: runs mavnav-compare on each
# flight (fusion-nav with mavnav's IMU figures, then with its own), scores the
# SITL flights against truth and the real flight against the autopilot's EKF.
# Usage: compare/run_comparison.sh [OUT_DIR] (default target/comparison).
# Needs: python3 with numpy and pymavlink (`pip install numpy pymavlink`) for
# the tools in compare/tools/ (tlog → samples CSV with pymavlink, an
# independent decoder; the scorer the figures were made with).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-target/comparison}
TOOLS=compare/tools
DATA=${MAVNAV_DATA_DIR:-$(pwd)/../shared/data}
REPEAT=${REPEAT:-9}
cargo build --release -p mavnav-compare
BIN=target/release/mavnav-compare
mkdir -p "$OUT"
samples() { # OUT_CSV TLOG highres|scaled
  [ -f "$1" ] || python3 "$TOOLS/tlog2samples.py" "$2" "$1" "$3" > /dev/null
}
ERLE="$OUT/erle_samples.csv"
samples "$ERLE" "$DATA/real/apm_erle_pxf_quad_flight/apm_erle_pxf_quad_flight.tlog" highres
samples "$OUT/sitl_samples.csv" "$DATA/sitl-ardupilot/sitl_ardupilot_flight.tlog" highres
samples "$OUT/sitl_samples50.csv" "$DATA/sitl-ardupilot/sitl_ardupilot_flight.tlog" scaled
samples "$OUT/faults_samples.csv" "$DATA/sitl-ardupilot-faults/sitl_ardupilot_faults.tlog" highres
# name | samples | truth | from_s | to_s   (truth "-" = score against the autopilot's reference CSV)
FLIGHTS="sitl|$OUT/sitl_samples.csv|$DATA/sitl-ardupilot/truth.csv|51|234
sitl50|$OUT/sitl_samples50.csv|$DATA/sitl-ardupilot/truth.csv|51|234
faults|$OUT/faults_samples.csv|$DATA/sitl-ardupilot-faults/truth.csv|51|269
erle|$ERLE|-|0|0"
while IFS='|' read -r name samples truth from to; do
  for imu in mavnav own; do
    dir="$OUT/$name-fimu_$imu"
    "$BIN" "$samples" --out-dir "$dir" --config config/ardupilot.toml --repeat "$REPEAT" --fusion-imu "$imu" > "$dir.log" 2>&1
    for est in mavnav fusion_nav; do
      if [ "$truth" = "-" ]; then
        score=$(python3 "$TOOLS/cmpref.py" "$dir/$est.csv" "$DATA/real/apm_erle_pxf_quad_flight/apm_erle_pxf_quad_flight_reference.csv")
      else
        score=$(python3 "$TOOLS/score.py" "$dir/$est.csv" "$truth" "$from" "$to")
      fi
      echo "$name fusion_imu=$imu $est: $score"
    done
    grep -E '^(mavnav|fusion-nav) +[0-9]|^speed ratio' "$dir.log" | sed "s/^/$name fusion_imu=$imu timing: /"
  done
done <<< "$FLIGHTS"
