#!/usr/bin/env python3
"""How old is the magnetometer reading a HIGHRES_IMU carries? (README, SITL section.)

Fits m_b = R_nb(t - lag)^T m_n + b (constant earth field m_n and body bias b,
least squares) to the fresh (changed) HIGHRES_IMU field readings, with the
attitude from the truth CSV taken `lag` earlier, and prints the residual RMS
for each lag. The lag with the smallest residual is the reading's age.

Usage: mag_delay_fit.py FLIGHT.tlog truth.csv [from_s to_s]
Needs numpy and pymavlink (dev tool; CI does not run it).
"""
import csv
import os
import sys

import numpy as np

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402


def rot(q):
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def main():
    tlog, truth = sys.argv[1], sys.argv[2]
    t0, t1 = (float(sys.argv[3]), float(sys.argv[4])) if len(sys.argv) > 4 else (50.0, 230.0)
    m = mavutil.mavlink_connection(tlog, dialect="ardupilotmega")
    times, fields = [], []
    while True:
        msg = m.recv_match(type="HIGHRES_IMU")
        if msg is None:
            break
        times.append(msg.time_usec * 1e-6)
        fields.append([msg.xmag, msg.ymag, msg.zmag])
    times, fields = np.array(times), np.array(fields)
    fresh = np.concatenate([[True], np.any(np.diff(fields, axis=0) != 0, axis=1)])
    with open(truth) as f:
        r = csv.reader(f)
        header = next(r)
        rows = np.array([[float(v) for v in row] for row in r])
    col = {k: i for i, k in enumerate(header)}
    tt = rows[:, col["time_usec"]] * 1e-6
    sel = fresh & (times > t0) & (times < t1)
    print(f"{sel.sum()} fresh readings ({fresh.sum() / (times[-1] - times[0]):.1f}/s) in {t0}-{t1} s")
    for lag_ms in [0, 10, 20, 30, 40, 45, 50, 60, 80, 100]:
        q = np.stack([np.interp(times[sel] - lag_ms * 1e-3, tt, rows[:, col[k]])
                      for k in ("qw", "qx", "qy", "qz")], 1)
        q /= np.linalg.norm(q, axis=1)[:, None]
        a = np.vstack([np.hstack([rot(qi).T, np.eye(3)]) for qi in q])
        b = fields[sel].reshape(-1)
        x, *_ = np.linalg.lstsq(a, b, rcond=None)
        res = np.sqrt(np.mean((a @ x - b) ** 2))
        print(f"lag {lag_ms:3d} ms: residual {res * 1000:.2f} mG")


if __name__ == "__main__":
    main()
