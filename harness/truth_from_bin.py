#!/usr/bin/env python3
"""The simulator's truth from an ArduPilot SITL dataflash log, as the truth
CSV `mavnav score` reads (boot time, the same clock as the IMU stamps):

    python3 harness/truth_from_bin.py OUT/logs/00000001.BIN OUT/truth.csv
    mavnav replay OUT/mavnav_in.tlog --config ardupilot --out e.csv
    mavnav score e.csv OUT/truth.csv --from A --to B

SIM carries the position (Lat, Lng, Alt) and attitude (Q1..Q4), SIM2 the
NED velocity (logged at other instants: interpolated to SIM's).
Only this scoring tool reads the truth, never the estimator.
"""

import bisect
import math
import sys

from pymavlink import mavutil

EARTH_R = 6378137.0


def main():
    src, dst = sys.argv[1], sys.argv[2]
    log = mavutil.mavlink_connection(src)
    sims, vel = [], []
    while True:
        m = log.recv_match(type=["SIM", "SIM2"])
        if m is None:
            break
        if m.get_type() == "SIM2":
            vel.append((m.TimeUS, (m.VN, m.VE, m.VD)))
        else:
            sims.append(m)
    vt = [t for t, _ in vel]

    def velocity_at(t):
        i = bisect.bisect_left(vt, t)
        if i == 0 or i == len(vt):
            return None
        (ta, a), (tb, b) = vel[i - 1], vel[i]
        if tb - ta > 200_000:
            return None
        w = (t - ta) / (tb - ta)
        return tuple(a[k] + w * (b[k] - a[k]) for k in range(3))

    origin = None
    rows = 0
    with open(dst, "w") as out:
        out.write("time_usec,lat_deg,lon_deg,alt_m,x_m,y_m,z_m,vn,ve,vd,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg\n")
        for m in sims:
            v = velocity_at(m.TimeUS)
            if v is None:
                continue
            if origin is None:
                origin = (m.Lat, m.Lng, m.Alt)
            lat0, lon0, alt0 = origin
            x = math.radians(m.Lat - lat0) * EARTH_R
            y = math.radians(m.Lng - lon0) * EARTH_R * math.cos(math.radians(lat0))
            z = -(m.Alt - alt0)
            yaw = m.Yaw if m.Yaw <= 180 else m.Yaw - 360
            out.write(
                f"{m.TimeUS},{m.Lat:.9f},{m.Lng:.9f},{m.Alt:.4f},{x:.4f},{y:.4f},{z:.4f},"
                f"{v[0]:.4f},{v[1]:.4f},{v[2]:.4f},{m.Q1:.7f},{m.Q2:.7f},{m.Q3:.7f},{m.Q4:.7f},"
                f"{m.Roll:.4f},{m.Pitch:.4f},{yaw:.4f}\n"
            )
            rows += 1
    print(f"{rows} truth rows written to {dst}")


if __name__ == "__main__":
    sys.exit(main())
