#!/usr/bin/env python3
"""Heading over a short log, checked against the gyros alone.

Over half a minute a MEMS gyro drifts well under a degree, so the yaw
integrated from the raw rates (Euler kinematics with the autopilot's roll and
pitch), started from the autopilot's heading at --anchor (a time it agreed
with magnetometer + declination), is a reference that no magnetometer
disturbance can reach. Prints the RMS and worst difference of our yaw and of
the autopilot's yaw against it, and the autopilot's heading resets.

    python3 compare/tools/gyro_heading_check.py FLIGHT.tlog OUR_ESTIMATES.csv \
        --anchor 1094.5 [--ulog source.ulg] [--series 2]

--series STEP also prints, every STEP seconds, both differences and the
magnetometer field's norm and inclination (tilt-compensated with the
autopilot's roll and pitch), to see how disturbed the anchor's field was.

Needs pymavlink (and pyulog for --ulog). Not used by the tests.
"""
import argparse
import bisect
import csv
import math

from pymavlink import mavutil


def wrap(d):
    return (d + 180.0) % 360.0 - 180.0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("tlog")
    ap.add_argument("estimates")
    ap.add_argument("--anchor", type=float, required=True, help="boot time, s")
    ap.add_argument("--ulog", help="source ULog: list EKF2 heading resets")
    ap.add_argument("--series", type=float, help="print the differences every STEP s")
    a = ap.parse_args()

    m = mavutil.mavlink_connection(a.tlog)
    att, imu = [], []
    while True:
        msg = m.recv_match(type=["ATTITUDE", "HIGHRES_IMU"])
        if msg is None:
            break
        if msg.get_type() == "ATTITUDE":
            att.append((msg.time_boot_ms / 1e3, math.degrees(msg.yaw), msg.roll, msg.pitch))
        else:
            imu.append((msg.time_usec / 1e6, msg.ygyro, msg.zgyro, msg.xmag, msg.ymag, msg.zmag))
    at = [x[0] for x in att]

    def att_at(t):
        return att[max(0, bisect.bisect(at, t) - 1)]

    # ψ̇ = (q sin φ + r cos φ) / cos θ
    psi, gyro = 0.0, []
    for i in range(1, len(imu)):
        t, q, r = imu[i][:3]
        _, _, roll, pitch = att_at(t)
        psi += math.degrees((q * math.sin(roll) + r * math.cos(roll)) / math.cos(pitch)) * (
            t - imu[i - 1][0]
        )
        gyro.append((t, psi))
    gt = [g[0] for g in gyro]

    def gyro_at(t):
        return gyro[max(0, bisect.bisect(gt, t) - 1)][1]

    base = att_at(a.anchor)[1] - gyro_at(a.anchor)

    def ref(t):
        return wrap(base + gyro_at(t))

    ours = [(int(r["time_usec"]) / 1e6, float(r["yaw_deg"])) for r in csv.DictReader(open(a.estimates))]
    start = ours[0][0]
    d_ours = [wrap(y - ref(t)) for t, y in ours]
    d_ap = [wrap(y - ref(t)) for t, y, _, _ in att if t >= start]

    def rms(v):
        return math.sqrt(sum(x * x for x in v) / len(v))

    print(f"reference: autopilot yaw at {a.anchor:.2f} s + integrated gyro; from {start:.2f} s")
    print(f"ours      − gyro reference: RMS {rms(d_ours):5.2f}°  worst {max(map(abs, d_ours)):5.2f}°")
    print(f"autopilot − gyro reference: RMS {rms(d_ap):5.2f}°  worst {max(map(abs, d_ap)):5.2f}°")
    if a.series:
        it = [x[0] for x in imu]
        yaw_ours = {round(t, 2): y for t, y in ours}
        ot = sorted(yaw_ours)

        def field(t):
            _, _, roll, pitch = att_at(t)
            mx, my, mz = imu[max(0, bisect.bisect(it, t) - 1)][3:]
            cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
            hx = mx * cp + my * sr * sp + mz * cr * sp
            hy = my * cr - mz * sr
            hz = -mx * sp + my * sr * cp + mz * cr * cp
            norm = math.sqrt(mx * mx + my * my + mz * mz)
            return norm, math.degrees(math.atan2(hz, math.hypot(hx, hy)))

        norm, incl = field(a.anchor)
        print(f"field at the anchor: |m| {norm:.3f} G, inclination {incl:.1f}°")
        print("   t s   ours−ref  autopilot−ref   |m| G  inclination °")
        t = start
        while t <= ours[-1][0]:
            yaw_ap = att_at(t)[1]
            j = max(0, bisect.bisect(ot, t) - 1)
            d_o = wrap(yaw_ours[ot[j]] - ref(t))
            norm, incl = field(t)
            print(f"{t:8.1f} {d_o:+9.1f} {wrap(yaw_ap - ref(t)):+13.1f}   {norm:6.3f} {incl:12.1f}")
            t += a.series
    if a.ulog:
        import pyulog

        u = pyulog.ULog(a.ulog, ["vehicle_local_position"])
        v = u.data_list[0].data
        rc = v["heading_reset_counter"]
        for j in range(1, len(rc)):
            if rc[j] != rc[j - 1]:
                print(
                    f"autopilot heading reset at {v['timestamp'][j] / 1e6:.3f} s: "
                    f"{math.degrees(v['delta_heading'][j]):+.2f}°"
                )


if __name__ == "__main__":
    main()
