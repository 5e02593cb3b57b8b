#!/usr/bin/env python3
"""Vertical position on 32 mock flights beyond the shipped seeds (the
docs/comparison.md paragraph on the mock vpos gap to fusion-nav).

usage: python3 compare/tools/vpos_seeds.py BIN OUTDIR [CONFIG ...]

Records the four scenarios (survey, figure8, cruise, air_start; PX4 flavour)
with 8 seeds each (917919 + 7919 i, i = 0..31) into OUTDIR (kept for the next
run), replays each with the embedded default and with every CONFIG given,
scores against the truth, and prints, per config, the mean vertical position
RMS and its paired difference to the default (mean ± standard error, flights
better). Then the best case for the mock's own GPS-height model: a causal
two-state Kalman filter on GPS height − baro height (the GPS error as a
Gauss–Markov process, τ = 60 s, σ = 1 m, and a random-walk baro bias) run on
each flight's decoded samples (`BIN decode`), scored against the truth.
Standard library only.
"""
import csv
import math
import os
import re
import subprocess
import sys

SCENARIOS = ["survey", "figure8", "cruise", "air_start"]
HERE = os.path.dirname(os.path.abspath(__file__))
SCENARIO_DIR = os.path.join(HERE, "..", "..", "sitl", "scenarios")


def run(*args):
    return subprocess.run(args, check=True, capture_output=True, text=True).stdout


def flights(binary, out):
    os.makedirs(out, exist_ok=True)
    for j, name in enumerate(SCENARIOS):
        text = open(os.path.join(SCENARIO_DIR, name + ".toml")).read()
        for k in range(8):
            seed = 917919 + 7919 * (8 * j + k)
            base = os.path.join(out, f"{name}-{k + 1}")
            if not os.path.exists(base + ".tlog"):
                with open(base + ".toml", "w") as f:
                    f.write(re.sub(r"(?m)^seed = \d+", f"seed = {seed}", text, count=1))
                run(binary, "sitl", "--scenario", base + ".toml", "--flavour", "px4",
                    "--record", base + ".tlog", "--truth", base + ".csv")
            yield base


def vpos(binary, base, config):
    est = base + ".est.csv"
    extra = ["--config", config] if config else []
    run(binary, "replay", base + ".tlog", "--out", est, *extra)
    score = run(binary, "score", est, base + ".csv", *extra)
    return float(re.search(r"position RMS vertical \(m\)\s+([0-9.]+)", score).group(1))


def baro_alt_m(p_pa):
    return 44330.0 * (1.0 - (p_pa / 101325.0) ** (1.0 / 5.255))


def interp(ts, vs, t):
    """Linear interpolation in sorted ts (clamped at the ends)."""
    lo, hi = 0, len(ts) - 1
    if t <= ts[0]:
        return vs[0]
    if t >= ts[hi]:
        return vs[hi]
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if ts[mid] <= t:
            lo = mid
        else:
            hi = mid
    f = (t - ts[lo]) / (ts[hi] - ts[lo])
    return vs[lo] + f * (vs[hi] - vs[lo])


def oracle_vpos(binary, base, tau=60.0, sigma=1.0, q=0.01, r=0.15, latency_s=0.06):
    dec = base + ".dec.csv"
    run(binary, "decode", base + ".tlog", "--out", dec)
    gps, baro = [], []
    for row in csv.DictReader(open(dec)):
        t = int(row["time_usec"]) * 1e-6
        if row["sensor"] == "gps" and row["alt_m"]:
            gps.append((t - latency_s, float(row["alt_m"])))
        elif row["sensor"] == "baro":
            baro.append((t, baro_alt_m(float(row["pressure_pa"]))))
    truth = [(int(r_["time_usec"]) * 1e-6, float(r_["alt_m"])) for r_ in csv.DictReader(open(base + ".csv"))]
    tt, ta = [t for t, _ in truth], [a for _, a in truth]
    bt, ba = [t for t, _ in baro], [a for _, a in baro]
    # State [g, b]: GPS height error (Gauss–Markov) and baro error (random
    # walk); measurement d = GPS − baro = g − b; the height is baro − b.
    x = [0.0, 0.0]
    p = [[sigma**2, 0.0], [0.0, 25.0]]
    errs, t_prev = [], None
    for t, alt in gps:
        if t_prev is not None:
            dt = t - t_prev
            f = math.exp(-dt / tau)
            x[0] *= f
            p = [[f * f * p[0][0] + sigma**2 * (1 - f * f), f * p[0][1]],
                 [f * p[1][0], p[1][1] + q * q * dt]]
        t_prev = t
        baro_here = interp(bt, ba, t)
        d = alt - baro_here
        ph = [p[0][0] - p[0][1], p[1][0] - p[1][1]]  # P Hᵀ, H = [1, −1]
        s = ph[0] - ph[1] + r * r
        k = [ph[0] / s, ph[1] / s]
        innov = d - (x[0] - x[1])
        x = [x[0] + k[0] * innov, x[1] + k[1] * innov]
        hp = [p[0][0] - p[1][0], p[0][1] - p[1][1]]
        p = [[p[i][j] - k[i] * hp[j] for j in range(2)] for i in range(2)]
        if t >= gps[0][0] + 5.0:
            true_baro_err = baro_here - interp(tt, ta, t)
            errs.append(true_baro_err - x[1])
    return math.sqrt(sum(e * e for e in errs) / len(errs))


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    binary, out, configs = sys.argv[1], sys.argv[2], sys.argv[3:]
    bases = list(flights(binary, out))
    base_v = [vpos(binary, b, None) for b in bases]
    print(f"default: mean vpos {sum(base_v) / len(base_v):.3f} m over {len(bases)} flights "
          f"(range {min(base_v):.2f}–{max(base_v):.2f})")
    for c in configs:
        v = [vpos(binary, b, c) for b in bases]
        d = [a - b for a, b in zip(v, base_v)]
        n = len(d)
        mean = sum(d) / n
        se = math.sqrt(sum((x - mean) ** 2 for x in d) / (n - 1) / n)
        better = sum(1 for x in d if x < 0)
        print(f"{c}: mean vpos {sum(v) / n:.3f} m, change {mean:+.3f} ± {se:.3f} m, better in {better} of {n}")
    o = [oracle_vpos(binary, b) for b in bases]
    print(f"two-state filter with the mock's true GPS-height model: mean vpos {sum(o) / len(o):.3f} m")


if __name__ == "__main__":
    main()
