#!/usr/bin/env bash
# Reproduces every figure of docs/comparison.md: runs mavnav-compare on each
# flight (fusion-nav with mavnav's IMU figures, then with its own), scores the
# SITL flights against truth and the real flight against the autopilot's EKF.
# Usage: compare/run_comparison.sh [OUT_DIR] (default /work/scratch/compare).
# Needs: the samples CSVs and scripts named below, python3 with numpy.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-/work/scratch/compare}
SCRATCH=${SCRATCH:-/work/scratch}
DATA=${MAVNAV_DATA_DIR:-$(pwd)/../shared/data}
REPEAT=${REPEAT:-9}
cargo build --release -p mavnav-compare
BIN=target/release/mavnav-compare
mkdir -p "$OUT"
ERLE="$OUT/erle_samples.csv"
if [ ! -f "$ERLE" ]; then
  python3 "$SCRATCH/tlog2samples.py" "$DATA/real/apm_erle_pxf_quad_flight/apm_erle_pxf_quad_flight.tlog" "$ERLE" highres
fi
# name | samples | truth | from_s | to_s   (truth "-" = score against the autopilot's reference CSV)
FLIGHTS="sitl|$SCRATCH/sitl_samples.csv|$DATA/sitl-ardupilot/truth.csv|51|234
sitl50|$SCRATCH/sitl_samples50.csv|$DATA/sitl-ardupilot/truth.csv|51|234
faults|$SCRATCH/faults_samples.csv|$DATA/sitl-ardupilot-faults/truth.csv|51|269
erle|$ERLE|-|0|0"
while IFS='|' read -r name samples truth from to; do
  for imu in mavnav own; do
    dir="$OUT/$name-fimu_$imu"
    "$BIN" "$samples" --out-dir "$dir" --config config/ardupilot.toml --repeat "$REPEAT" --fusion-imu "$imu" > "$dir.log" 2>&1
    for est in mavnav fusion_nav; do
      if [ "$truth" = "-" ]; then
        score=$(python3 "$SCRATCH/cmpref.py" "$dir/$est.csv" "$DATA/real/apm_erle_pxf_quad_flight/apm_erle_pxf_quad_flight_reference.csv")
      else
        score=$(python3 "$SCRATCH/score.py" "$dir/$est.csv" "$truth" "$from" "$to")
      fi
      echo "$name fusion_imu=$imu $est: $score"
    done
    grep -E '^(mavnav|fusion-nav) +[0-9]|^speed ratio' "$dir.log" | sed "s/^/$name fusion_imu=$imu timing: /"
  done
done <<< "$FLIGHTS"
