#!/usr/bin/env python3
"""Fly the real ArduCopter firmware (SITL) on mavnav's estimate, closed loop.

A benchmark, not a CI test: it needs an ArduCopter SITL build
(../shared/ardupilot-sitl/ says how, ~15 min on 2 cores) and pymavlink
(the build's venv has it). It starts `arducopter` (quad, real time), then
`mavnav run` on SITL's second serial port (TCP 5762), and flies from the
first (TCP 5760): GUIDED take-off to 10 m, a 30 s hold, a 20 m square at
3 m/s, a fast leg (40 m out and back at 8 m/s), a 30 s hold, then, if asked,
a hold with a GPS outage (`--gps-outage-s`, SIM_GPS1_ENABLE 0) and a hold
across a mavnav restart (`--restart-mavnav`: SIGKILL, started again), LAND. The stream on 5760 carries the simulator's truth
(SIM_STATE, which only this script reads), EKF3's estimate
(LOCAL_POSITION_NED) and mavnav's ODOMETRY (ArduPilot forwards it), so one
recording scores all three. Writes OUT/flight.json, OUT/flight.png (with
matplotlib: errors against time, what reset, the track), and OUT/flight.tlog,
mavnav.log, mavnav_in.tlog: what mavnav received, for `mavnav replay`,
and arducopter's logs).

    python3 harness/ardupilot.py --arducopter PATH/build/sitl/bin/arducopter \
        --mavnav target/release/mavnav --source mavnav --out /tmp/flight

--source mavnav: EKF3 takes horizontal position and velocity (and vertical
velocity) from mavnav's ODOMETRY (VISO_TYPE 1, EK3_SRC1_POSXY/VELXY/VELZ 6);
--source gps: the baseline, mavnav running but not fused (VISO_TYPE 0).
--sensors realistic adds vibration, IMU noise, GPS noise and lag, wind.

Scores (metres, RMS / max), with the EKF frame tied to the truth over the
ground time before take-off (a translation: both are NED):
  vehicle_vs_setpoint_holds  truth vs the commanded position in the two plain
                             holds (each hold, the outage and restart ones too,
                             in per_hold)
  ekf_vs_truth               EKF3's position vs truth, airborne
  odometry_vs_truth          mavnav's ODOMETRY vs truth, airborne (its own origin, tied the same way)
and what was said: STATUSTEXTs (EKF3's and mavnav's), EKF_STATUS_REPORT
flag changes, mavnav's ODOMETRY reset_counter changes, and its end-of-run
summary (rest seconds, GPS resets) from mavnav.log.
"""

import argparse
import json
import math
import os
import signal
import struct
import subprocess
import sys
import time

from pymavlink import mavutil

EARTH_R = 6378137.0

PARAMS = {
    "common": {
        "SERIAL1_PROTOCOL": 2,
        "SERIAL1_BAUD": 921,
        "ARMING_CHECK": 0,
        "WPNAV_SPEED": 300,
        "DISARM_DELAY": 5,
    },
    "mavnav": {
        "VISO_TYPE": 1,
        "VISO_DELAY_MS": 30,
        "EK3_SRC1_POSXY": 6,
        "EK3_SRC1_VELXY": 6,
        "EK3_SRC1_VELZ": 6,
        "EK3_SRC1_POSZ": 1,
        "EK3_SRC1_YAW": 1,
    },
    "gps": {
        "VISO_TYPE": 0,
        "EK3_SRC1_POSXY": 3,
        "EK3_SRC1_VELXY": 3,
        "EK3_SRC1_VELZ": 3,
        "EK3_SRC1_POSZ": 1,
        "EK3_SRC1_YAW": 1,
    },
    # The set of the recorded flight in ../shared/data/sitl-ardupilot
    # (its summary.json, parameters_set).
    "realistic": {
        "SIM_VIB_MOT_MAX": 250, "SIM_ACC1_RND": 0.6, "SIM_ACC2_RND": 0.6,
        "SIM_GYR1_RND": 7, "SIM_GYR2_RND": 7,
        "SIM_ACC1_BIAS_X": 0.08, "SIM_ACC1_BIAS_Y": -0.06, "SIM_ACC1_BIAS_Z": 0.1,
        "SIM_ACC2_BIAS_X": -0.05, "SIM_ACC2_BIAS_Y": 0.07, "SIM_ACC2_BIAS_Z": -0.08,
        "SIM_GYR1_BIAS_X": 0.0052, "SIM_GYR1_BIAS_Y": -0.0044, "SIM_GYR1_BIAS_Z": 0.0035,
        "SIM_GYR2_BIAS_X": -0.0035, "SIM_GYR2_BIAS_Y": 0.0052, "SIM_GYR2_BIAS_Z": -0.0026,
        "SIM_DRIFT_SPEED": 0.05, "SIM_DRIFT_TIME": 5, "INS_GYR_CAL": 0,
        "SIM_BARO_RND": 0.35, "SIM_BARO_DRIFT": 0.002, "SIM_BAR2_RND": 0.35, "SIM_BAR2_DRIFT": -0.001,
        "SIM_GPS1_HZ": 5, "SIM_GPS1_LAG_MS": 100, "SIM_GPS1_ACC": 0.8, "SIM_GPS1_NOISE": 0.5,
        "SIM_GPS1_VERR_X": 0.2, "SIM_GPS1_VERR_Y": 0.2, "SIM_GPS1_VERR_Z": 0.3,
        "SIM_MAG_RND": 3, "COMPASS_OFS_X": 15, "COMPASS_OFS_Y": -10, "COMPASS_OFS_Z": 10,
        "SIM_WIND_SPD": 3, "SIM_WIND_DIR": 240, "SIM_WIND_TURB": 1, "SIM_INS_THR_MIN": 0.2,
    },
}


def ned_of(lat_deg, lon_deg, alt_m, origin):
    lat0, lon0, alt0 = origin
    n = math.radians(lat_deg - lat0) * EARTH_R
    e = math.radians(lon_deg - lon0) * EARTH_R * math.cos(math.radians(lat0))
    return (n, e, -(alt_m - alt0))


def rms(v):
    return math.sqrt(sum(x * x for x in v) / len(v)) if v else float("nan")


class Flight:
    def __init__(self, conn, log):
        self.m = conn
        self.log = log
        self.truth = []  # (t_wall, n, e, d)
        self.ekf = []  # (t_wall, n, e, d)
        self.odom = []  # (t_wall, x, y, z, reset_counter)
        self.statustext = []
        self.setpoint = None  # (n, e, d) in the EKF frame while holding
        self.holds = []  # (name, t_start, t_end, (n, e, d))
        self.segments = []  # (name, t_start, t_end)
        self.ekf_flags = []  # (t_wall, EKF_STATUS_REPORT flags) at each change
        self.events = []  # (t_wall, what) the harness did
        self.truth_origin = None
        self.airborne = None  # (t_takeoff, t_land)
        self.t0 = time.time()

    def pump(self, seconds, until=None):
        end = time.time() + seconds
        while time.time() < end:
            msg = self.m.recv_match(blocking=True, timeout=0.2)
            if msg is None:
                continue
            now = time.time()
            # tlog: [u64 big-endian UNIX µs][frame]
            self.log.write(struct.pack(">Q", int(now * 1e6)) + msg.get_msgbuf())
            t = msg.get_type()
            if t == "SIM_STATE":
                lat, lon = msg.lat_int * 1e-7, msg.lon_int * 1e-7
                if self.truth_origin is None:
                    self.truth_origin = (lat, lon, msg.alt)
                self.truth.append((now,) + ned_of(lat, lon, msg.alt, self.truth_origin))
            elif t == "LOCAL_POSITION_NED":
                self.ekf.append((now, msg.x, msg.y, msg.z))
            elif t == "ODOMETRY" and msg.get_srcComponent() == 197:
                self.odom.append((now, msg.x, msg.y, msg.z, msg.reset_counter))
            elif t == "EKF_STATUS_REPORT":
                if not self.ekf_flags or self.ekf_flags[-1][1] != msg.flags:
                    self.ekf_flags.append((now, msg.flags))
            elif t == "STATUSTEXT":
                self.statustext.append((now, f"{msg.get_srcComponent()}: {msg.text}"))
                print(f"  STATUSTEXT {msg.get_srcComponent()}: {msg.text}", flush=True)
            if until is not None and until(msg):
                return msg
        return None

    def command(self, cmd, *params):
        p = list(params) + [0] * (7 - len(params))
        self.m.mav.command_long_send(1, 1, cmd, 0, *p)

    def ekf_pos(self):
        return self.ekf[-1][1:] if self.ekf else None

    def goto(self, n, e, d):
        self.m.mav.set_position_target_local_ned_send(
            0, 1, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED, 0b110111111000, n, e, d, 0, 0, 0, 0, 0, 0, 0, 0
        )

    def fly_to(self, n, e, d, tol=0.5, timeout=60):
        start = time.time()
        while time.time() - start < timeout:
            self.goto(n, e, d)
            self.pump(0.5)
            p = self.ekf_pos()
            if p and math.dist(p, (n, e, d)) < tol:
                return True
        return False

    def hold(self, name, n, e, d, seconds, during=None):
        """Hold (n, e, d) for `seconds`; `during(elapsed_s)` is called every 0.5 s."""
        print(name, flush=True)
        t0 = time.time()
        while time.time() - t0 < seconds:
            self.goto(n, e, d)
            self.pump(0.5)
            if during is not None:
                during(time.time() - t0)
        self.holds.append((name, t0, time.time(), (n, e, d)))

    def event(self, what):
        print(f"  [{time.time() - self.t0:6.1f} s] {what}", flush=True)
        self.events.append((time.time(), what))

    def set_param(self, name, value):
        self.m.mav.param_set_send(1, 1, name.encode(), float(value), mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        self.event(f"{name} = {value}")

    def change_speed(self, mps):
        self.command(mavutil.mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, mps, -1)


def nearest(series, t):
    # series sorted by time; binary search
    lo, hi = 0, len(series) - 1
    if hi < 0:
        return None
    while lo < hi:
        mid = (lo + hi) // 2
        if series[mid][0] < t:
            lo = mid + 1
        else:
            hi = mid
    best = series[lo]
    if lo > 0 and abs(series[lo - 1][0] - t) < abs(best[0] - t):
        best = series[lo - 1]
    return best if abs(best[0] - t) < 0.1 else None


def offset_on_ground(series, truth, t_end, truth_at=None):
    """Mean of (series − truth) over the 5 s before t_end (on the ground).
    `truth_at(t)`: the truth row at t (default: the nearest sample within
    0.1 s; harness/px4.py passes its interpolating lookup)."""
    at = truth_at or (lambda t: nearest(truth, t))
    d = [[], [], []]
    for s in series:
        if t_end - 5.0 <= s[0] <= t_end:
            tr = at(s[0])
            if tr:
                for k in range(3):
                    d[k].append(s[1 + k] - tr[1 + k])
    return [sum(x) / len(x) if x else 0.0 for x in d]


def pyplot():
    """matplotlib's pyplot (Agg), or None with a message when it is missing."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("no matplotlib: plot skipped (pip install matplotlib)")
        return None
    return plt


def horizontal_errors(series, truth, off, t0, t1):
    errs = []
    for s in series:
        if t0 <= s[0] <= t1:
            tr = nearest(truth, s[0])
            if tr:
                errs.append(math.hypot(s[1] - off[0] - tr[1], s[2] - off[1] - tr[2]))
    return errs


def score(f):
    t_up, t_down = f.airborne
    off_ekf = offset_on_ground(f.ekf, f.truth, t_up)
    off_odom = offset_on_ground(f.odom, f.truth, t_up)
    hold_errs = []
    per_hold = []
    for name, a, b, (n, e, d) in f.holds:
        errs = []
        for tr in f.truth:
            if a + 5.0 <= tr[0] <= b:  # settled
                errs.append(math.hypot(tr[1] + off_ekf[0] - n, tr[2] + off_ekf[1] - e))
        if name in ("hold 1", "hold 2"):
            hold_errs += errs
        per_hold.append({"name": name, "rms_m": rms(errs), "max_m": max(errs) if errs else None})
    ekf = horizontal_errors(f.ekf, f.truth, off_ekf, t_up, t_down)
    odom = horizontal_errors(f.odom, f.truth, off_odom, t_up, t_down)
    per_segment = []
    for name, a, b in f.segments:
        ee = horizontal_errors(f.ekf, f.truth, off_ekf, a, b)
        oe = horizontal_errors(f.odom, f.truth, off_odom, a, b)
        per_segment.append({"name": name, "ekf_rms_m": rms(ee), "ekf_max_m": max(ee) if ee else None,
                            "odometry_rms_m": rms(oe), "odometry_max_m": max(oe) if oe else None})
    resets = []
    for o in f.odom:
        if not resets or resets[-1][1] != o[4]:
            resets.append((round(o[0] - f.t0, 1), o[4]))
    return {
        "vehicle_vs_setpoint_holds": {"rms_m": rms(hold_errs), "max_m": max(hold_errs) if hold_errs else None, "per_hold": per_hold},
        "ekf_vs_truth": {"rms_m": rms(ekf), "max_m": max(ekf) if ekf else None, "n": len(ekf)},
        "odometry_vs_truth": {"rms_m": rms(odom), "max_m": max(odom) if odom else None, "n": len(odom)},
        "per_segment": per_segment,
        "odometry_reset_counters": sorted({o[4] for o in f.odom}),
        "odometry_reset_counter_changes": resets,
    }, off_ekf, off_odom


def plot(f, off_ekf, off_odom, path):
    """Errors against time and the track; skipped with a message without matplotlib."""
    plt = pyplot()
    if plt is None:
        return
    t_up, t_down = f.airborne
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(12, 10), gridspec_kw={"height_ratios": [1, 1.3]})
    top = 0.0
    for series, off, label, colour in [(f.ekf, off_ekf, "EKF3 vs truth", "C0"),
                                       (f.odom, off_odom, "mavnav ODOMETRY vs truth", "C1")]:
        ts, es = [], []
        for s in series:
            if t_up - 5 <= s[0] <= t_down + 5:
                tr = nearest(f.truth, s[0])
                if tr:
                    ts.append(s[0] - f.t0)
                    es.append(math.hypot(s[1] - off[0] - tr[1], s[2] - off[1] - tr[2]))
        ax.plot(ts, es, label=label, lw=0.8, color=colour)
        if es:
            top = max(top, sorted(es)[int(0.99 * (len(es) - 1))])
    for name, a, b, (n, e, d) in f.holds:
        ts, es = [], []
        for tr in f.truth:
            if a <= tr[0] <= b:
                ts.append(tr[0] - f.t0)
                es.append(math.hypot(tr[1] + off_ekf[0] - n, tr[2] + off_ekf[1] - e))
        ax.plot(ts, es, color="C2", lw=1.2, label="vehicle vs setpoint (holds)" if name == "hold 1" else None)
        ax.axvspan(a - f.t0, b - f.t0, color="0.9", zorder=-1)
        ax.text(a - f.t0, 0.0, name, fontsize=7, va="bottom")
    for name, a, b in f.segments:
        if not name.startswith("hold"):
            ax.axvspan(a - f.t0, b - f.t0, color="#ddeeff", zorder=-1)
            ax.text(a - f.t0, 0.0, name, fontsize=7, va="bottom")
    ax.set_xlabel("s since the harness started")
    ax.set_ylabel("horizontal error, m (axis at 1.5 × the 99th percentile)")
    ax.set_ylim(0.0, max(0.3, 1.5 * top))
    last = None
    for o in f.odom:
        if last is not None and o[4] != last:
            ax.axvline(o[0] - f.t0, color="r", ls="--", lw=0.8)
            ax.text(o[0] - f.t0, ax.get_ylim()[1] * 0.9, f"reset_counter {o[4]}", color="r", fontsize=7, rotation=90)
        last = o[4]
    for t, what in f.events:
        ax.axvline(t - f.t0, color="g", ls=":", lw=0.8)
        ax.text(t - f.t0, ax.get_ylim()[1] * 0.5, what, color="g", fontsize=7, rotation=90)
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(alpha=0.3)
    for series, off, label, colour in [(f.truth, (0, 0), "truth", "k"), (f.ekf, off_ekf, "EKF3", "C0"),
                                       (f.odom, off_odom, "mavnav ODOMETRY", "C1")]:
        pts = [(s[2] - off[1], s[1] - off[0]) for s in series if t_up - 5 <= s[0] <= t_down + 5]
        ax2.plot([p[0] for p in pts], [p[1] for p in pts], label=label, lw=0.8, color=colour)
    ax2.set_xlabel("east, m")
    ax2.set_ylabel("north, m")
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"plot written to {path}")


def start_mavnav(a, n):
    """`mavnav run` on SITL's second serial port; the n-th start logs and records to its own files."""
    tag = "" if n == 0 else f"_{n + 1}"
    return subprocess.Popen(
        [os.path.abspath(a.mavnav), "run", "--connect", f"tcpout:127.0.0.1:{5762 + 10 * a.instance}", "--config", a.config,
         "--record", os.path.join(a.out, f"mavnav_in{tag}.tlog")],
        stdout=open(os.path.join(a.out, f"mavnav{tag}.log"), "w"), stderr=subprocess.STDOUT,
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arducopter", required=True)
    ap.add_argument("--mavnav", default="target/release/mavnav")
    ap.add_argument("--config", default="ardupilot", help="mavnav --config")
    ap.add_argument("--source", choices=["mavnav", "gps"], default="mavnav")
    ap.add_argument("--sensors", choices=["default", "realistic"], default="default")
    ap.add_argument("--out", required=True)
    ap.add_argument("--hold-s", type=float, default=30.0)
    ap.add_argument("--square-m", type=float, default=20.0)
    ap.add_argument("--fast-m", type=float, default=40.0, help="the fast leg's length, out and back (0: none)")
    ap.add_argument("--fast-mps", type=float, default=8.0)
    ap.add_argument("--gps-outage-s", type=float, default=0.0,
                    help="a hold with the GPS off (SIM_GPS1_ENABLE 0) for this long, then 15 s with it back")
    ap.add_argument("--restart-mavnav", action="store_true",
                    help="a hold at the square's far corner across a mavnav restart in flight (SIGKILL, 2 s, started again)")
    ap.add_argument("--instance", type=int, default=0,
                    help="SITL instance (-I): its ports are 5760 + 10·I and 5762 + 10·I, so flights can run side by side")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="an ArduPilot parameter over the harness's set (repeatable)")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    ardupilot_root = os.path.abspath(os.path.join(os.path.dirname(a.arducopter), "../../.."))
    parm = os.path.join(a.out, "harness.parm")
    params = dict(PARAMS["common"], **PARAMS[a.source])
    if a.sensors == "realistic":
        params.update(PARAMS["realistic"])
    for kv in a.param:
        k, _, v = kv.partition("=")
        params[k.strip()] = float(v)
    with open(parm, "w") as p:
        for k, v in params.items():
            p.write(f"{k} {v}\n")
    defaults = os.path.join(ardupilot_root, "Tools/autotest/default_params/copter.parm") + "," + parm
    sitl = subprocess.Popen(
        [os.path.abspath(a.arducopter), "--model", "quad", "--speedup", "1", "-w", f"-I{a.instance}", "--defaults", defaults],
        cwd=a.out, stdout=open(os.path.join(a.out, "arducopter.log"), "w"), stderr=subprocess.STDOUT,
    )
    mavnav = None
    starts = 0
    try:
        conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{5760 + 10 * a.instance}", source_system=255, retries=60)
        conn.wait_heartbeat(timeout=60)
        mavnav = start_mavnav(a, starts)
        starts += 1
        log = open(os.path.join(a.out, "flight.tlog"), "wb")
        f = Flight(conn, log)
        for msg_id, hz in [(108, 50), (32, 20), (245, 2), (193, 5)]:
            f.command(mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)
        print("waiting for EKF3 to have a position", flush=True)
        t0 = time.time()
        while time.time() - t0 < 120:
            msg = f.pump(1.0, until=lambda m: m.get_type() == "EKF_STATUS_REPORT" and (m.flags & 0x10) and (m.flags & 0x08))
            if msg is not None and time.time() - t0 > 30:
                break
        f.pump(10.0)  # ground time for the frame tie
        conn.set_mode("GUIDED")
        f.pump(1.0)
        f.command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196)
        f.pump(2.0)
        t_up = time.time()
        f.command(mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 10)
        f.pump(1.0)
        # Climb: wait for the EKF to say 9.5 m.
        start = time.time()
        while time.time() - start < 40:
            f.pump(0.5)
            p = f.ekf_pos()
            if p and p[2] < -9.5:
                break
        f.segments.append(("take-off", t_up, time.time()))
        home = f.ekf_pos()
        n0, e0 = (home[0], home[1]) if home else (0.0, 0.0)
        d0 = -10.0
        f.hold("hold 1", n0, e0, d0, a.hold_s)
        s = a.square_m
        seg = time.time()
        for dn, de in [(s, 0), (s, s), (0, s), (0, 0)]:
            f.fly_to(n0 + dn, e0 + de, d0)
        f.segments.append(("square", seg, time.time()))
        if a.fast_m > 0:
            seg = time.time()
            f.change_speed(a.fast_mps)
            f.fly_to(n0 + a.fast_m, e0, d0, tol=1.0)
            f.fly_to(n0, e0, d0, tol=0.5)
            f.change_speed(params["WPNAV_SPEED"] / 100.0)
            f.segments.append(("fast leg", seg, time.time()))
        f.hold("hold 2", n0, e0, d0, a.hold_s)
        if a.gps_outage_s > 0:
            f.set_param("SIM_GPS1_ENABLE", 0)
            f.hold("GPS outage", n0, e0, d0, a.gps_outage_s)
            f.set_param("SIM_GPS1_ENABLE", 1)
            f.hold("after the outage", n0, e0, d0, 15.0)
        if a.restart_mavnav:
            # Away from the origin, so that a restarted mavnav that took a
            # new origin would show as a jump.
            f.fly_to(n0 + s, e0 + s, d0)

            def restart(elapsed, state={"done": False}):
                nonlocal mavnav, starts
                if not state["done"] and elapsed >= 5.0:
                    state["done"] = True
                    mavnav.kill()
                    mavnav.wait(10)
                    f.event("mavnav killed")
                    f.pump(2.0)
                    mavnav = start_mavnav(a, starts)
                    starts += 1
                    f.event("mavnav started again")
            f.hold("mavnav restart", n0 + s, e0 + s, d0, 45.0, during=restart)
            f.fly_to(n0, e0, d0)
        conn.set_mode("LAND")
        start = time.time()
        t_down = None
        while time.time() - start < 60:
            f.pump(0.5)
            if not conn.motors_armed():
                t_down = time.time()
                break
        f.airborne = (t_up + 3.0, (t_down or time.time()) - 6.0)
        f.pump(3.0)
        log.close()
        scores, off_ekf, off_odom = score(f)
        result = {
            "source": a.source,
            "sensors": a.sensors,
            "params": params,
            "scores": scores,
            "statustext": [[round(t - f.t0, 1), x] for t, x in f.statustext],
            "ekf_status_flags": [[round(t - f.t0, 1), hex(x)] for t, x in f.ekf_flags],
            "events": [[round(t - f.t0, 1), x] for t, x in f.events],
            "landed": t_down is not None,
        }
        plot(f, off_ekf, off_odom, os.path.join(a.out, "flight.png"))
    finally:
        if mavnav is not None:
            mavnav.send_signal(signal.SIGINT)
            try:
                mavnav.wait(10)
            except subprocess.TimeoutExpired:
                mavnav.kill()
        sitl.terminate()
        sitl.wait(10)
    with open(os.path.join(a.out, "mavnav.log")) as ml:
        result["mavnav_log_tail"] = [l.rstrip() for l in ml.readlines()[-60:]]
        ml.seek(0)
        result["mavnav_warnings"] = [l.rstrip() for l in ml if "WARN" in l][:40]
    with open(os.path.join(a.out, "flight.json"), "w") as out:
        json.dump(result, out, indent=1)
    print(json.dumps(result["scores"], indent=1))


if __name__ == "__main__":
    sys.exit(main())
