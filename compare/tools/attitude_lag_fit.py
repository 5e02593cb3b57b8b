#!/usr/bin/env python3
"""Is the estimated attitude late? (README, SITL section: imu.lag_ms.)

Regresses the roll and pitch errors of an estimates CSV against the truth's
roll and pitch rates: err ≈ −rate · τ means the estimate lags truth by τ.
Prints ρ, τ and the RMS error before and after removing the lag term.

Usage: attitude_lag_fit.py estimates.csv truth.csv [from_s to_s]
Needs numpy (dev tool; CI does not run it).
"""
import csv
import sys

import numpy as np


def load(path):
    with open(path) as f:
        r = csv.reader(f)
        header = next(r)
        rows = list(r)
    idx = {k: i for i, k in enumerate(header)}
    return lambda k: np.array([float(x[idx[k]]) if x[idx[k]] != "" else np.nan for x in rows])


def main():
    est, truth = load(sys.argv[1]), load(sys.argv[2])
    t0, t1 = (float(sys.argv[3]), float(sys.argv[4])) if len(sys.argv) > 4 else (60.0, 230.0)
    te, tt = est("time_usec") * 1e-6, truth("time_usec") * 1e-6
    m = (te > t0) & (te < t1)
    for c in ("roll_deg", "pitch_deg"):
        tr = np.interp(te[m], tt, truth(c))
        err = (est(c)[m] - tr + 180) % 360 - 180
        rate = np.gradient(tr, te[m])
        ok = np.isfinite(err) & np.isfinite(rate)
        k = np.sum(rate[ok] * err[ok]) / np.sum(rate[ok] ** 2)
        rho = np.corrcoef(rate[ok], err[ok])[0, 1]
        before = np.sqrt(np.mean(err[ok] ** 2))
        after = np.sqrt(np.mean((err[ok] - k * rate[ok]) ** 2))
        print(f"{c}: rho {rho:+.2f}, lag {-k * 1000:.1f} ms, RMS {before:.3f} -> {after:.3f} deg")


if __name__ == "__main__":
    main()
