#!/usr/bin/env python3
"""Per-compass summary of a bench tlog (the vehicle at rest): for RAW_IMU,
SCALED_IMU2 and SCALED_IMU3, the mean field's norm (mG), its inclination and
its tilt-compensated heading (levelled with that IMU's own mean specific
force), beside the median ATTITUDE yaw. Independent of mavnav (pymavlink).

Usage: python3 compare/tools/compass_check.py FLIGHT.tlog   (needs pymavlink)
"""
import math
import statistics as st
import sys

from pymavlink import mavutil

m = mavutil.mavlink_connection(sys.argv[1])
imus = {'RAW_IMU': [], 'SCALED_IMU2': [], 'SCALED_IMU3': []}
yaw = []
while True:
    x = m.recv_match(type=list(imus) + ['ATTITUDE'])
    if x is None:
        break
    if x.get_type() == 'ATTITUDE':
        yaw.append(math.degrees(x.yaw))
        continue
    imus[x.get_type()].append((x.xacc, x.yacc, x.zacc, x.xmag, x.ymag, x.zmag))
if yaw:
    print(f"ATTITUDE yaw median {st.median(yaw):.1f} deg ({len(yaw)} messages)")
for name, v in imus.items():
    if not v:
        print(f"{name}: none")
        continue
    ax, ay, az, mx, my, mz = (st.mean(a[i] for a in v) for i in range(6))
    # FRD body at rest: f = (g sinθ, −g sinφ cosθ, −g cosφ cosθ).
    roll = math.atan2(-ay, -az)
    pitch = math.atan2(ax, math.hypot(ay, az))
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    # The field levelled (rotated by roll and pitch into the horizontal frame).
    xh = mx * cp + my * sr * sp + mz * cr * sp
    yh = my * cr - mz * sr
    zh = -mx * sp + my * sr * cp + mz * cr * cp
    norm = math.sqrt(mx * mx + my * my + mz * mz)
    print(f"{name}: {len(v)} samples, roll {math.degrees(roll):.1f} pitch {math.degrees(pitch):.1f} deg, "
          f"field {norm:.0f} mG, inclination {math.degrees(math.asin(zh / norm)):.0f} deg, "
          f"heading {math.degrees(math.atan2(-yh, xh)):.1f} deg")
