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
REAL="$DATA/real"
samples "$OUT/erle_samples.csv" "$REAL/apm_erle_pxf_quad_flight/apm_erle_pxf_quad_flight.tlog" highres
samples "$OUT/cubeorange_samples.csv" "$REAL/px4_cubeorange_takeoff_land/px4_cubeorange_takeoff_land.tlog" highres
samples "$OUT/fmuv5_samples.csv" "$REAL/px4_fmuv5_failed_takeoff/px4_fmuv5_failed_takeoff.tlog" highres
samples "$OUT/sitl_samples.csv" "$DATA/sitl-ardupilot/sitl_ardupilot_flight.tlog" highres
samples "$OUT/sitl_samples50.csv" "$DATA/sitl-ardupilot/sitl_ardupilot_flight.tlog" scaled
samples "$OUT/faults_samples.csv" "$DATA/sitl-ardupilot-faults/sitl_ardupilot_faults.tlog" highres
# The mock autopilot's survey and cruise (PX4 flavour, 200 Hz), recorded here.
cargo build --release -p mavnav
for sc in survey cruise; do
  [ -f "$OUT/mock_$sc.tlog" ] || target/release/mavnav sitl --scenario "$sc" --flavour px4 \
    --record "$OUT/mock_$sc.tlog" --truth "$OUT/mock_${sc}_truth.csv" > /dev/null
  samples "$OUT/mock_${sc}_samples.csv" "$OUT/mock_$sc.tlog" highres
done
# name | samples | truth ("-": the autopilot's reference CSV below) | from_s | to_s | config | reference
FLIGHTS="sitl|$OUT/sitl_samples.csv|$DATA/sitl-ardupilot/truth.csv|51|234|config/ardupilot.toml|
sitl50|$OUT/sitl_samples50.csv|$DATA/sitl-ardupilot/truth.csv|51|234|config/ardupilot.toml|
faults|$OUT/faults_samples.csv|$DATA/sitl-ardupilot-faults/truth.csv|51|269|config/ardupilot.toml|
mock_survey|$OUT/mock_survey_samples.csv|$OUT/mock_survey_truth.csv|0|1e9|config/default.toml|
mock_cruise|$OUT/mock_cruise_samples.csv|$OUT/mock_cruise_truth.csv|0|1e9|config/default.toml|
erle|$OUT/erle_samples.csv|-|0|0|config/ardupilot.toml|$REAL/apm_erle_pxf_quad_flight/apm_erle_pxf_quad_flight_reference.csv
cubeorange|$OUT/cubeorange_samples.csv|-|0|0|config/px4.toml|$REAL/px4_cubeorange_takeoff_land/px4_cubeorange_takeoff_land_reference.csv
fmuv5|$OUT/fmuv5_samples.csv|-|0|0|config/px4.toml|$REAL/px4_fmuv5_failed_takeoff/px4_fmuv5_failed_takeoff_reference.csv"
while IFS='|' read -r name samples truth from to config reference; do
  for imu in mavnav own; do
    dir="$OUT/$name-fimu_$imu"
    "$BIN" "$samples" --out-dir "$dir" --config "$config" --repeat "$REPEAT" --fusion-imu "$imu" > "$dir.log" 2>&1
    for est in mavnav fusion_nav; do
      if [ "$truth" = "-" ]; then
        score=$(python3 "$TOOLS/cmpref.py" "$dir/$est.csv" "$reference")
      else
        score=$(python3 "$TOOLS/score.py" "$dir/$est.csv" "$truth" "$from" "$to")
      fi
      echo "$name fusion_imu=$imu $est: $score"
    done
    grep -E '^(mavnav|fusion-nav) +[0-9]|^speed ratio' "$dir.log" | sed "s/^/$name fusion_imu=$imu timing: /"
  done
done <<< "$FLIGHTS"
