#!/usr/bin/env python3
"""Fly the real PX4 firmware (SITL, its built-in SIH quad) on mavnav's estimate, closed loop.

A benchmark, not a CI test: it needs a PX4 SITL build (`px4_sitl_default`;
../shared/px4-sitl/ says how, ~6 min on 2 cores), pymavlink and, for the
plot, matplotlib; pyulog (optional) adds what EKF2 did from PX4's own log.
It boots `px4 -d` (SIH quad, real time, lockstep) in a fresh OUT/rootfs with
the harness's parameters (PX4_PARAM_* environment, read back over MAVLink),
starts `mavnav run --connect udpin:0.0.0.0:14540 --config px4` on PX4's
onboard link (14580 -> 14540) and flies from the GCS link (udpout to 18570;
PX4 answers the harness's address): OFFBOARD (position setpoints at 20 Hz,
streamed before the switch), arm, 5 m up, a 30 s hold, 10 m north (the
setpoint moves at --leg-mps; 0: a step), a 30 s hold, back, a 15 s hold,
AUTO.LAND, disarm. Truth is SIH's HIL_STATE_QUATERNION on its own link
(19450 -> 19410, asked for at 50 Hz), read by the harness only. PX4
forwards mavnav's ODOMETRY (component 197) to the GCS link (both links run
with -f), so one recording scores EKF2 and mavnav. One flight ~ 3.5 min.

    python3 harness/px4.py --px4 PX4/build/px4_sitl_default/bin/px4 \
        --mavnav target/release/mavnav --source mavnav --out /tmp/px4flight

--source mavnav: EKF2 fuses mavnav's ODOMETRY (EKF2_EV_CTRL 15: position,
velocity, height, yaw; EKF2_EV_DELAY 30) and not GPS (EKF2_GPS_CTRL 0),
height reference baro (EKF2_HGT_REF 0); --source gps: the baseline, EKF2 on
GPS with SITL's defaults (EKF2_EV_CTRL 0), mavnav running but not fused.
Both: COM_RCL_EXCEPT 4, NAV_RCL_ACT 0, NAV_DLL_ACT 0 (no RC, no GCS needed).
--param NAME=VALUE overrides (repeatable). The mavnav binary is copied to
OUT/mavnav first (it may be rebuilt during the flight) and the copy runs.

Writes OUT/flight.json (scores, below; STATUSTEXTs; events; mode, landed,
ESTIMATOR_STATUS flag changes; reset_counter steps; the parameters asked
and read back; mavnav's end-of-run summary and its distinct warnings, from
mavnav.log; mavnav_summary.json, from `--summary-json`; and with pyulog
`ulog`: EKF2's fusion of each source, its reset counters, the vision
sample's age when PX4 took it, PX4's log messages), OUT/flight.png
(errors against time, north and down against time), OUT/flight.tlog (the
GCS and SIH links), mavnav.log, mavnav_in.tlog (what mavnav received, for
`mavnav replay`), px4.log, rootfs/log/*/*.ulg and, with pyulog, truth.csv
(SIH's truth from the .ulg on PX4's boot clock, the columns
truth_from_bin.py writes, for `mavnav score`).

Scores (metres, m/s), the EKF frame and mavnav's each tied to the truth by
a translation over the 5 s on the ground before arming (all are NED):
  ekf_vs_truth               EKF2's LOCAL_POSITION_NED vs truth, airborne:
                             horizontal and vertical RMS / max, horizontal
                             velocity RMS
  vehicle_vs_setpoint_holds  truth vs the commanded position in the three
                             holds, from 5 s into each (settled): horizontal
                             and vertical RMS / max, and per hold
  leg                        the 10 m leg as flown: the mean truth position
                             of the settled hold 2 minus hold 1 (and back:
                             hold 3 minus hold 2), and the same seen by EKF2
  odometry_vs_truth          mavnav's ODOMETRY (as PX4 forwards it) vs truth,
                             airborne: horizontal RMS / max; per axis (N, E,
                             D) position and velocity RMS next to the mean σ
                             ODOMETRY's covariance claims and the fraction of
                             samples inside 2σ (velocity rotated to NED when
                             sent in the body frame)
  resets                     EKF2: LOCAL_POSITION_NED jumps (more than 0.25 m
                             off its own prediction from the last sample),
                             PX4's ODOMETRY reset_counter steps; mavnav: its
                             ODOMETRY reset_counter steps
  mavnav                     latency p50/p99, the autopilot clock rate and
                             the IMU rate, from its summary JSON
PX4 sends HIGHRES_IMU (mavnav's input) with EKF2's estimated gyro, accel
and mag biases subtracted: fusing mavnav closes a loop through them
(`ulog.ekf2_biases_in_highres_imu` has their size).
Latency as PX4 sees it (vehicle_visual_odometry timestamp − timestamp_sample,
which is mavnav's time_usec through PX4's timesync) is in `ulog`; PX4's
timesync needs 500 TIMESYNC exchanges (50 s) before it converges, before
that it stamps vision at arrival (age 0): hence --min-ground-s 60.
"""

import os

os.environ.setdefault("MAVLINK20", "1")

import argparse
import bisect
import glob
import hashlib
import json
import math
import re
import select
import shutil
import signal
import struct
import subprocess
import sys
import time

from pymavlink import mavutil

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ardupilot import ned_of, offset_on_ground, pyplot, rms  # noqa: E402  (same folder; pymavlink already set to MAVLink 2)

PARAMS = {
    "common": {
        "COM_RCL_EXCEPT": 4,  # no RC: offboard is not a failsafe
        "NAV_RCL_ACT": 0,
        "NAV_DLL_ACT": 0,
    },
    "mavnav": {
        "EKF2_EV_CTRL": 15,  # horizontal position, vertical position, velocity, yaw
        "EKF2_GPS_CTRL": 0,
        "EKF2_HGT_REF": 0,  # baro (3 would be vision)
        "EKF2_EV_DELAY": 30,
    },
    "gps": {
        "EKF2_EV_CTRL": 0,
    },
}

# PX4 custom_mode: main mode in bits 16–23, sub mode in 24–31.
MAIN_MODES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED",
              8: "RATTITUDE", 9: "SIMPLE", 10: "TERMINATION"}
AUTO_MODES = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND", 7: "RTGS",
              8: "FOLLOW_TARGET", 9: "PRECLAND", 10: "VTOL_TAKEOFF"}
LANDED_STATES = {0: "undefined", 1: "on ground", 2: "in air", 3: "taking off", 4: "landing"}
PREARM_OK = 0x10000000  # MAV_SYS_STATUS_PREARM_CHECK
EST_VEL_HORIZ, EST_POS_HORIZ_REL = 0x02, 0x08
MAV_FRAME_BODY_FRD = 12


def mode_name(custom_mode):
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    name = MAIN_MODES.get(main, f"main {main}")
    if main == 4:
        name += "." + AUTO_MODES.get(sub, f"sub {sub}")
    return name


def rotate(q, v):
    """v (body) to the frame q (w, x, y, z: body → local) rotates it into."""
    w, x, y, z = q
    r = [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
         [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
         [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
    return r, [sum(r[i][k] * v[k] for k in range(3)) for i in range(3)]


def upper3(c):
    """The 3×3 top-left block of a MAVLink 6×6 upper-triangle covariance (21 floats)."""
    return [[c[0], c[1], c[2]], [c[1], c[6], c[7]], [c[2], c[7], c[11]]]


def rotate_cov(r, s):
    rs = [[sum(r[i][k] * s[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
    return [[sum(rs[i][k] * r[j][k] for k in range(3)) for j in range(3)] for i in range(3)]


def sigma(v):
    return math.sqrt(v) if v is not None and v >= 0 and math.isfinite(v) else float("nan")


class Truth:
    """(t_wall, n, e, d, vn, ve, vd) samples, linearly interpolated."""

    def __init__(self):
        self.rows = []
        self.t = []

    def append(self, row):
        self.rows.append(row)
        self.t.append(row[0])

    def at(self, t):
        i = bisect.bisect_left(self.t, t)
        if i == 0 or i == len(self.t):
            return None
        a, b = self.rows[i - 1], self.rows[i]
        if b[0] - a[0] > 0.2:
            return None
        w = (t - a[0]) / (b[0] - a[0])
        return [a[k] + w * (b[k] - a[k]) for k in range(len(a))]


class Flight:
    def __init__(self, gcs, sih, log, t0):
        self.gcs, self.sih = gcs, sih
        self.log = log
        self.t0 = t0
        self.sysid = None  # PX4's (MAV_SYS_ID = instance + 1)
        self.truth = Truth()
        self.truth_origin = None
        self.ekf = []  # (t, n, e, d, vn, ve, vd)
        self.ekf_jumps = []  # (t, dn, de, dd)
        self._last_lpos = None
        self.odom = []  # mavnav's: (t, n, e, d, vn, ve, vd, reset_counter, σn, σe, σd, σvn, σve, σvd, quality)
        self.odom_frames = set()
        self.px4_odom_resets = []  # (t, reset_counter) at each change of PX4's own ODOMETRY
        self.statustext = []
        self.acks = []
        self.params = {}
        self.est_flags = []  # (t, ESTIMATOR_STATUS flags) at each change
        self.landed = []  # (t, landed_state) at each change
        self.modes = []  # (t, mode name, armed) at each change
        self.armed = False
        self.mode = None
        self.health_ok = False
        self.setpoint = None  # (n, e, d) streamed at 20 Hz while set
        self.setpoints = []  # (t, n, e, d) as sent
        self.holds = []  # (name, t_start, t_end, (n, e, d))
        self.segments = []  # (name, t_start, t_end)
        self.events = []
        self.last_odom_wall = None
        self._next_sp = 0.0
        self._next_hb = 0.0
        self.airborne = None

    def handle(self, msg, now):
        self.log.write(struct.pack(">Q", int(now * 1e6)) + msg.get_msgbuf())
        t = msg.get_type()
        comp = msg.get_srcComponent()
        if t == "HIL_STATE_QUATERNION":
            lat, lon, alt = msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3
            if self.truth_origin is None:
                self.truth_origin = (lat, lon, alt)
            self.truth.append((now,) + ned_of(lat, lon, alt, self.truth_origin) + (msg.vx * 0.01, msg.vy * 0.01, msg.vz * 0.01))
        elif t == "LOCAL_POSITION_NED":
            row = (now, msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
            if self._last_lpos is not None:
                tb, p = self._last_lpos
                dt = (msg.time_boot_ms - tb) * 1e-3
                if 0 < dt < 0.5:
                    d = [row[1 + k] - (p[1 + k] + p[4 + k] * dt) for k in range(3)]
                    if math.sqrt(sum(x * x for x in d)) > 0.25:
                        self.ekf_jumps.append((now,) + tuple(d))
                        if len(self.ekf_jumps) <= 5:
                            print(f"  [{now - self.t0:6.1f} s] LOCAL_POSITION_NED jump {math.sqrt(sum(x * x for x in d)):.2f} m"
                                  + (" (further ones counted, not printed)" if len(self.ekf_jumps) == 5 else ""), flush=True)
            self._last_lpos = (msg.time_boot_ms, row)
            self.ekf.append(row)
        elif t == "ODOMETRY":
            if comp == 197:
                self.odometry(msg, now)
            elif comp == 1:
                if not self.px4_odom_resets or self.px4_odom_resets[-1][1] != msg.reset_counter:
                    self.px4_odom_resets.append((now, msg.reset_counter))
        elif t == "HEARTBEAT":
            if comp == 1 and msg.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4:
                self.sysid = msg.get_srcSystem()
                armed = bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
                mode = mode_name(msg.custom_mode)
                if (mode, armed) != (self.mode, self.armed):
                    self.modes.append((now, mode, armed))
                    print(f"  [{now - self.t0:6.1f} s] mode {mode}, {'armed' if armed else 'disarmed'}", flush=True)
                self.mode, self.armed = mode, armed
        elif t == "ESTIMATOR_STATUS":
            if not self.est_flags or self.est_flags[-1][1] != msg.flags:
                self.est_flags.append((now, msg.flags))
        elif t == "EXTENDED_SYS_STATE":
            if not self.landed or self.landed[-1][1] != msg.landed_state:
                self.landed.append((now, msg.landed_state))
        elif t == "SYS_STATUS":
            self.health_ok = bool(msg.onboard_control_sensors_health & PREARM_OK)
        elif t == "STATUSTEXT":
            self.statustext.append((now, f"{comp}: {msg.text}"))
            print(f"  STATUSTEXT {comp}: {msg.text}", flush=True)
        elif t == "COMMAND_ACK":
            self.acks.append((now, msg.command, msg.result))
            print(f"  COMMAND_ACK {msg.command}: {msg.result}", flush=True)
        elif t == "PARAM_VALUE":
            v = msg.param_value
            if msg.param_type in (mavutil.mavlink.MAV_PARAM_TYPE_INT32, mavutil.mavlink.MAV_PARAM_TYPE_UINT32,
                                  mavutil.mavlink.MAV_PARAM_TYPE_INT16, mavutil.mavlink.MAV_PARAM_TYPE_INT8,
                                  mavutil.mavlink.MAV_PARAM_TYPE_UINT8, mavutil.mavlink.MAV_PARAM_TYPE_UINT16):
                v = struct.unpack("<i", struct.pack("<f", v))[0]  # PX4 sends integers bytewise
            self.params[msg.param_id] = v

    def odometry(self, m, now):
        self.last_odom_wall = now
        self.odom_frames.add((m.frame_id, m.child_frame_id))
        pc = upper3(m.pose_covariance)
        v = [m.vx, m.vy, m.vz]
        vc = upper3(m.velocity_covariance)
        if m.child_frame_id == MAV_FRAME_BODY_FRD:
            r, v = rotate(m.q, v)
            vc = rotate_cov(r, vc) if math.isfinite(m.velocity_covariance[0]) else vc
        self.odom.append((now, m.x, m.y, m.z, v[0], v[1], v[2], m.reset_counter,
                          sigma(pc[0][0]), sigma(pc[1][1]), sigma(pc[2][2]),
                          sigma(vc[0][0]), sigma(vc[1][1]), sigma(vc[2][2]), m.quality))

    def tick(self, now):
        if now >= self._next_hb:
            self._next_hb = now + 1.0
            self.gcs.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        if self.setpoint is not None and now >= self._next_sp:
            self._next_sp = now + 0.05
            n, e, d = self.setpoint
            self.gcs.mav.set_position_target_local_ned_send(
                int((now - self.t0) * 1000) & 0xFFFFFFFF, self.sysid or 1, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED,
                0b110111111000, n, e, d, 0, 0, 0, 0, 0, 0, 0, 0)
            self.setpoints.append((now, n, e, d))

    def pump(self, seconds, until=None):
        end = time.time() + seconds
        socks = [self.gcs.port, self.sih.port]
        while True:
            now = time.time()
            if now >= end:
                return None
            self.tick(now)
            select.select(socks, [], [], min(0.02, end - now))
            for conn in (self.gcs, self.sih):
                while True:
                    msg = conn.recv_msg()
                    if msg is None:
                        break
                    if msg.get_type() == "BAD_DATA":
                        continue
                    self.handle(msg, time.time())
                    if until is not None and until(msg):
                        return msg

    def command(self, cmd, *params, conn=None):
        p = list(params) + [0] * (7 - len(params))
        (conn or self.gcs).mav.command_long_send(self.sysid or 1, 1, cmd, 0, *p)

    def command_ack(self, cmd, *params, tries=3, timeout=3.0):
        """Send a COMMAND_LONG until it is acknowledged; its result (None: no answer)."""
        for _ in range(tries):
            self.command(cmd, *params)
            ack = self.pump(timeout, until=lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd)
            if ack is not None:
                return ack.result
        return None

    def event(self, what):
        now = time.time()
        print(f"  [{now - self.t0:6.1f} s] {what}", flush=True)
        self.events.append((now, what))

    def ekf_pos(self):
        return self.ekf[-1][1:4] if self.ekf else None

    def ekf_mean(self, seconds):
        now = time.time()
        rows = [r for r in self.ekf if r[0] >= now - seconds]
        return [sum(r[1 + k] for r in rows) / len(rows) for k in range(3)] if rows else None

    def hold(self, name, n, e, d, seconds):
        print(name, flush=True)
        self.setpoint = (n, e, d)
        t0 = time.time()
        self.pump(seconds)
        self.holds.append((name, t0, time.time(), (n, e, d)))

    def move(self, name, a, b, mps, settle_tol=0.3, timeout=30.0):
        """The setpoint from a to b at mps (0: a step), then until EKF2 is within settle_tol of b."""
        t0 = time.time()
        dist = math.dist(a, b)
        if mps > 0 and dist > 0:
            dur = dist / mps
            while True:
                w = min(1.0, (time.time() - t0) / dur)
                self.setpoint = tuple(a[k] + w * (b[k] - a[k]) for k in range(3))
                if w >= 1.0:
                    break
                self.pump(0.05)
        self.setpoint = tuple(b)
        start = time.time()
        while time.time() - start < timeout:
            self.pump(0.2)
            p = self.ekf_pos()
            if p and math.dist(p, b) < settle_tol:
                break
        self.segments.append((name, t0, time.time()))


def errors(series, truth, off, t0, t1):
    """(t, eN, eE, eD, evN, evE, evD) of series (offset removed) vs truth in [t0, t1]."""
    out = []
    for s in series:
        if t0 <= s[0] <= t1:
            tr = truth.at(s[0])
            if tr:
                out.append((s[0],) + tuple(s[1 + k] - off[k] - tr[1 + k] for k in range(3))
                           + tuple(s[4 + k] - tr[4 + k] for k in range(3)))
    return out


def stats(v):
    v = [x for x in v if x is not None and math.isfinite(x)]
    return {"rms": rms(v), "max": max((abs(x) for x in v), default=None), "n": len(v)}


def mean(v):
    v = [x for x in v if x is not None and math.isfinite(x)]
    return sum(v) / len(v) if v else None


def score(f):
    t_up, t_down = f.airborne
    off_ekf = offset_on_ground(f.ekf, None, t_up - 1.0, f.truth.at)
    off_odom = offset_on_ground(f.odom, None, t_up - 1.0, f.truth.at)
    # Vehicle vs setpoint (truth in the EKF frame) in each settled hold.
    per_hold, all_h, all_v = [], [], []
    means = {}
    for name, a, b, (n, e, d) in f.holds:
        h, v, pts = [], [], []
        for tr in f.truth.rows:
            if a + 5.0 <= tr[0] <= b:
                p = [tr[1 + k] + off_ekf[k] for k in range(3)]
                pts.append(p)
                h.append(math.hypot(p[0] - n, p[1] - e))
                v.append(p[2] - d)
        all_h += h
        all_v += v
        ekf_pts = [r[1:4] for r in f.ekf if a + 5.0 <= r[0] <= b]
        means[name] = ([sum(p[k] for p in pts) / len(pts) for k in range(3)] if pts else None,
                       [sum(p[k] for p in ekf_pts) / len(ekf_pts) for k in range(3)] if ekf_pts else None)
        per_hold.append({"name": name, "setpoint_ned": [n, e, d], "horizontal": stats(h), "vertical": stats(v)})

    def leg(a, b, commanded):
        (ta, ea), (tb, eb) = means.get(a, (None, None)), means.get(b, (None, None))
        out = {"from": a, "to": b, "commanded_ned_m": commanded}
        if ta and tb:
            dt = [tb[k] - ta[k] for k in range(3)]
            out["truth_ned_m"] = dt
            out["truth_horizontal_m"] = math.hypot(dt[0], dt[1])
        if ea and eb:
            de = [eb[k] - ea[k] for k in range(3)]
            out["ekf_ned_m"] = de
        return out

    ekf = errors(f.ekf, f.truth, off_ekf, t_up, t_down)
    odo = errors(f.odom, f.truth, off_odom, t_up, t_down)
    odo_rows = [o for o in f.odom if t_up <= o[0] <= t_down and f.truth.at(o[0])]
    axes = {}
    for k, ax in enumerate("NED"):
        pe = [e[1 + k] for e in odo]
        ve = [e[4 + k] for e in odo]
        ps = [o[8 + k] for o in odo_rows]
        vs = [o[11 + k] for o in odo_rows]
        axes[ax] = {
            "pos_rms_m": rms(pe), "pos_max_m": max(map(abs, pe), default=None), "pos_sigma_mean_m": mean(ps),
            "pos_within_2sigma": mean([1.0 if abs(x) <= 2 * s else 0.0 for x, s in zip(pe, ps) if math.isfinite(s)]),
            "vel_rms_mps": rms(ve), "vel_max_mps": max(map(abs, ve), default=None), "vel_sigma_mean_mps": mean(vs),
            "vel_within_2sigma": mean([1.0 if abs(x) <= 2 * s else 0.0 for x, s in zip(ve, vs) if math.isfinite(s)]),
        }
    per_segment = []
    for name, a, b in f.segments:
        ee = errors(f.ekf, f.truth, off_ekf, a, b)
        oe = errors(f.odom, f.truth, off_odom, a, b)
        per_segment.append({"name": name, "ekf_horizontal": stats([math.hypot(e[1], e[2]) for e in ee]),
                            "odometry_horizontal": stats([math.hypot(e[1], e[2]) for e in oe])})
    resets = []
    for o in f.odom:
        if not resets or resets[-1][1] != o[7]:
            resets.append((round(o[0] - f.t0, 1), o[7]))
    quality = [o[14] for o in odo_rows]
    n_hold = len(f.holds)
    return {
        "ekf_vs_truth": {"horizontal": stats([math.hypot(e[1], e[2]) for e in ekf]),
                         "vertical": stats([e[3] for e in ekf]),
                         "horizontal_velocity": stats([math.hypot(e[4], e[5]) for e in ekf])},
        "vehicle_vs_setpoint_holds": {"horizontal": stats(all_h), "vertical": stats(all_v), "per_hold": per_hold},
        "leg": [leg("hold 1", "hold 2", [f.leg_m, 0.0, 0.0])] + ([leg("hold 2", "hold 3", [-f.leg_m, 0.0, 0.0])] if n_hold > 2 else []),
        "odometry_vs_truth": {"horizontal": stats([math.hypot(e[1], e[2]) for e in odo]),
                              "vertical": stats([e[3] for e in odo]), "per_axis": axes,
                              "quality_min": min(quality, default=None), "frames": sorted(f.odom_frames),
                              "rate_hz": len(odo_rows) / (t_down - t_up) if t_down > t_up else None},
        "per_segment": per_segment,
        "resets": {  # each list: its first 200 entries; n_*: how many
            "n_ekf_local_position_jumps": len(f.ekf_jumps),
            "ekf_local_position_jumps": [[round(t - f.t0, 1)] + [round(x, 3) for x in d] for t, *d in f.ekf_jumps[:200]],
            "n_px4_odometry_reset_counter_changes": len(f.px4_odom_resets),
            "px4_odometry_reset_counter_changes": [[round(t - f.t0, 1), c] for t, c in f.px4_odom_resets[:200]],
            "n_mavnav_odometry_reset_counter_changes": len(resets),
            "mavnav_odometry_reset_counter_changes": resets[:200],
        },
        "frame_offsets_m": {"ekf_minus_truth": off_ekf, "odometry_minus_truth": off_odom},
    }, off_ekf, off_odom


def plot(f, off_ekf, off_odom, path):
    """Errors against time and the track; skipped with a message without matplotlib."""
    plt = pyplot()
    if plt is None:
        return
    t_up, t_down = f.airborne
    a0, a1 = t_up - 5, t_down + 5
    fig, axs = plt.subplots(4, 1, figsize=(12, 14), sharex=True)
    ee = errors(f.ekf, f.truth, off_ekf, a0, a1)
    oe = errors(f.odom, f.truth, off_odom, a0, a1)
    tt = lambda rows: [r[0] - f.t0 for r in rows]  # noqa: E731
    ax = axs[0]
    ax.plot(tt(ee), [math.hypot(e[1], e[2]) for e in ee], lw=0.8, label="EKF2 vs truth", color="C0")
    ax.plot(tt(oe), [math.hypot(e[1], e[2]) for e in oe], lw=0.8, label="mavnav ODOMETRY vs truth", color="C1")
    ax.plot(tt(oe), [2 * math.hypot(o[8], o[9]) / math.sqrt(2) for o in f.odom if a0 <= o[0] <= a1 and f.truth.at(o[0])],
            lw=0.6, ls="--", color="C1", label="ODOMETRY claimed 2σ (horizontal, per axis)")
    for name, a, b, (n, e, d) in f.holds:
        rows = [tr for tr in f.truth.rows if a <= tr[0] <= b]
        ax.plot(tt(rows), [math.hypot(tr[1] + off_ekf[0] - n, tr[2] + off_ekf[1] - e) for tr in rows],
                color="C2", lw=1.2, label="vehicle vs setpoint (holds)" if name == "hold 1" else None)
    ax.set_ylabel("horizontal error, m")
    ax = axs[1]
    ax.plot(tt(ee), [e[3] for e in ee], lw=0.8, label="EKF2 − truth (down)", color="C0")
    ax.plot(tt(oe), [e[3] for e in oe], lw=0.8, label="ODOMETRY − truth (down)", color="C1")
    ax.set_ylabel("vertical error, m")
    ax = axs[2]
    ax.plot(tt(oe), [e[4] for e in oe], lw=0.7, label="ODOMETRY vN − truth")
    ax.plot(tt(oe), [e[5] for e in oe], lw=0.7, label="ODOMETRY vE − truth")
    ax.plot(tt(oe), [e[6] for e in oe], lw=0.7, label="ODOMETRY vD − truth")
    ax.plot(tt(ee), [math.hypot(e[4], e[5]) for e in ee], lw=0.7, color="C0", alpha=0.5, label="EKF2 |v_h − truth|")
    ax.set_ylabel("velocity error, m/s")
    ax = axs[3]
    tr = [r for r in f.truth.rows if a0 <= r[0] <= a1]
    ax.plot(tt(tr), [r[1] + off_ekf[0] for r in tr], color="k", lw=1, label="truth N (EKF frame)")
    ax.plot(tt(tr), [r[3] + off_ekf[2] for r in tr], color="0.4", lw=1, label="truth D (EKF frame)")
    ek = [r for r in f.ekf if a0 <= r[0] <= a1]
    ax.plot(tt(ek), [r[1] for r in ek], color="C0", lw=0.7, label="EKF2 N")
    ax.plot(tt(ek), [r[3] for r in ek], color="C0", lw=0.7, ls="--", label="EKF2 D")
    sp = [r for r in f.setpoints if a0 <= r[0] <= a1]
    ax.plot(tt(sp), [r[1] for r in sp], color="C3", lw=0.7, label="setpoint N")
    ax.plot(tt(sp), [r[3] for r in sp], color="C3", lw=0.7, ls="--", label="setpoint D")
    ax.set_ylabel("m")
    ax.set_xlabel("s since the harness started")
    for a in axs:
        for name, s, e, _ in f.holds:
            a.axvspan(s - f.t0, e - f.t0, color="0.92", zorder=-1)
        for name, s, e in f.segments:
            a.axvspan(s - f.t0, e - f.t0, color="#ddeeff", zorder=-1)
        for t, what in f.events:
            a.axvline(t - f.t0, color="g", ls=":", lw=0.6)
        last = None
        for o in f.odom:
            if last is not None and o[7] != last:
                a.axvline(o[0] - f.t0, color="r", ls="--", lw=0.8)
            last = o[7]
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="upper right")
    for name, s, e, _ in f.holds:
        axs[0].text(s - f.t0, 0, name, fontsize=7, va="bottom")
    for t, what in f.events:
        if t >= a0 - 10:
            axs[3].text(t - f.t0, axs[3].get_ylim()[0], what, color="g", fontsize=6, rotation=90, va="bottom")
    lim = [math.hypot(e[1], e[2]) for e in ee + oe]
    if lim:
        axs[0].set_ylim(0, max(0.3, 1.5 * sorted(lim)[int(0.99 * (len(lim) - 1))]))
    axs[0].set_xlim(a0 - 10 - f.t0, a1 - f.t0)
    fig.suptitle(f"PX4 SIH, source {f.source}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    print(f"plot written to {path}")


def ulog_summary(out_dir, truth_csv):
    """What EKF2 did, from PX4's .ulg (None without pyulog or a log); writes truth_csv."""
    try:
        import numpy as np
        from pyulog import ULog
    except ImportError:
        return {"skipped": "no pyulog (VENV/bin/pip install pyulog)"}
    logs = sorted(glob.glob(os.path.join(out_dir, "rootfs", "log", "*", "*.ulg")), key=os.path.getmtime)
    if not logs:
        return {"skipped": "no .ulg in rootfs/log"}
    u = ULog(logs[-1])
    topics = {}
    for d in u.data_list:
        if d.multi_id == 0:
            topics[d.name] = d.data
    res = {"file": os.path.relpath(logs[-1], out_dir)}
    air = None
    if "vehicle_land_detected" in topics:
        ld = topics["vehicle_land_detected"]
        air = (ld["timestamp"], ld["landed"])

    def in_air(ts):
        if air is None:
            return np.ones(len(ts), bool)
        i = np.clip(np.searchsorted(air[0], ts, side="right") - 1, 0, len(air[0]) - 1)
        return air[1][i] == 0

    aid = {}
    for src in ("ev_pos", "ev_vel", "ev_hgt", "ev_yaw", "gnss_pos", "gnss_vel", "gnss_hgt", "baro_hgt", "mag"):
        d = topics.get("estimator_aid_src_" + src)
        if d is None:
            continue
        m = in_air(d["timestamp"])
        tr = [d[k] for k in d if k.startswith("test_ratio[")] or ([d["test_ratio"]] if "test_ratio" in d else [])
        trm = np.max(np.abs(np.vstack(tr)), axis=0) if tr else None
        aid[src] = {"n_air": int(m.sum()),
                    "fused_air": float(np.mean(d["fused"][m])) if m.any() else None,
                    "rejected_air": float(np.mean(d["innovation_rejected"][m])) if m.any() else None,
                    "test_ratio_p99_air": float(np.percentile(trm[m], 99)) if trm is not None and m.any() else None}
    res["aid_src"] = aid
    fl = topics.get("estimator_status_flags")
    if fl is not None:
        m = in_air(fl["timestamp"])
        keys = ["cs_ev_pos", "cs_ev_vel", "cs_ev_hgt", "cs_ev_yaw", "cs_gnss_pos", "cs_gnss_vel", "cs_gps_hgt",
                "cs_baro_hgt", "cs_inertial_dead_reckoning", "cs_ev_yaw_fault", "cs_baro_fault", "cs_mag_fault"]
        res["status_flags_air_fraction"] = {k: float(np.mean(fl[k][m])) for k in keys if k in fl and m.any()}
        res["status_flags_starts_stops"] = {k: int(np.sum(np.abs(np.diff(fl[k].astype(int))))) for k in keys[:7] if k in fl}
    lp = topics.get("vehicle_local_position")
    if lp is not None:
        res["local_position_resets"] = {k: int(lp[k][-1] - lp[k][0]) for k in
                                        ("xy_reset_counter", "z_reset_counter", "vxy_reset_counter", "vz_reset_counter",
                                         "heading_reset_counter") if k in lp}
        res["local_position_reset_times_s"] = {k: [round(float(t) * 1e-6, 2) for t in lp["timestamp"][1:][np.diff(lp[k]) != 0]]
                                               for k in ("xy_reset_counter", "z_reset_counter") if k in lp}
    sb = topics.get("estimator_sensor_bias")
    if sb is not None and len(sb["timestamp"]) > 0:
        # PX4's HIGHRES_IMU (mavnav's IMU and magnetometer) is sent with these EKF2 estimates subtracted.
        def norm(k):
            return np.sqrt(sum(sb[f"{k}[{i}]"].astype(np.float64) ** 2 for i in range(3)))
        res["ekf2_biases_in_highres_imu"] = {
            k: {"max_norm": float(np.max(norm(k))), "last": [float(sb[f"{k}[{i}]"][-1]) for i in range(3)]}
            for k in ("gyro_bias", "accel_bias", "mag_bias") if f"{k}[0]" in sb}
    vo = topics.get("vehicle_visual_odometry")
    if vo is not None:
        lag = (vo["timestamp"].astype(np.int64) - vo["timestamp_sample"].astype(np.int64)) * 1e-3
        m = in_air(vo["timestamp"])
        synced = lag != 0
        res["vision"] = {"n": int(len(lag)), "rate_hz": float(len(lag) / ((vo["timestamp"][-1] - vo["timestamp"][0]) * 1e-6)) if len(lag) > 1 else None,
                         "unsynced_fraction": float(np.mean(~synced)),
                         "unsynced_fraction_air": float(np.mean(~synced[m])) if m.any() else None,
                         "first_synced_s": float(vo["timestamp"][synced][0] * 1e-6) if synced.any() else None,
                         "age_ms_p50_air": float(np.percentile(lag[m & synced], 50)) if (m & synced).any() else None,
                         "age_ms_p99_air": float(np.percentile(lag[m & synced], 99)) if (m & synced).any() else None}
    ts = topics.get("timesync_status")
    if ts is not None and len(ts["timestamp"]) > 1:
        res["timesync"] = {"observed_offset_us_std": float(np.std(ts["observed_offset"])),
                           "estimated_offset_us_last": int(ts["estimated_offset"][-1]),
                           "round_trip_us_p50": float(np.median(ts["round_trip_time"]))}
    msgs = {}
    for lm in u.logged_messages:
        k = lm.log_level_str() + " " + re.sub(r"[0-9]+(\.[0-9]+)?", "#", lm.message.strip())
        msgs[k] = msgs.get(k, 0) + 1
    res["log_messages"] = [[k, v] for k, v in msgs.items()]
    # Truth on PX4's boot clock (the IMU's in mavnav_in.tlog), for `mavnav score`.
    g, lv, at = (topics.get("vehicle_global_position_groundtruth"), topics.get("vehicle_local_position_groundtruth"),
                 topics.get("vehicle_attitude_groundtruth"))
    if g is not None and lv is not None and at is not None and len(lv["timestamp"]) > 1:
        # The local groundtruth is logged at 50 Hz, the global one at 10: rows at the local one's instants.
        t = lv["timestamp"].astype(np.float64)
        ip = lambda d, k: np.interp(t, d["timestamp"].astype(np.float64), d[k])  # noqa: E731
        lat, lon, alt = ip(g, "lat"), ip(g, "lon"), ip(g, "alt")
        vn, ve, vd = lv["vx"], lv["vy"], lv["vz"]
        q = [ip(at, f"q[{i}]") for i in range(4)]
        qn = np.sqrt(sum(x * x for x in q))
        sg = np.where(q[0] < 0, -1.0, 1.0)  # the same rotation with w ≥ 0
        q = [sg * x / qn for x in q]
        x, y, z = lv["x"] - lv["x"][0], lv["y"] - lv["y"][0], lv["z"] - lv["z"][0]
        w, qx, qy, qz = q
        roll = np.degrees(np.arctan2(2 * (w * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy)))
        pitch = np.degrees(np.arcsin(np.clip(2 * (w * qy - qz * qx), -1, 1)))
        yaw = np.degrees(np.arctan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz)))
        with open(truth_csv, "w") as out:
            out.write("time_usec,lat_deg,lon_deg,alt_m,x_m,y_m,z_m,vn,ve,vd,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg\n")
            for i in range(len(t)):
                out.write(f"{int(t[i])},{lat[i]:.9f},{lon[i]:.9f},{alt[i]:.4f},{x[i]:.4f},{y[i]:.4f},{z[i]:.4f},"
                          f"{vn[i]:.4f},{ve[i]:.4f},{vd[i]:.4f},{w[i]:.7f},{qx[i]:.7f},{qy[i]:.7f},{qz[i]:.7f},"
                          f"{roll[i]:.4f},{pitch[i]:.4f},{yaw[i]:.4f}\n")
        res["truth_csv"] = {"rows": len(t), "rate_hz": float(len(t) / ((t[-1] - t[0]) * 1e-6))}
    return res


def mavnav_log(path):
    """mavnav.log: its end-of-run summary and its distinct WARN/ERROR lines with counts."""
    try:
        lines = open(path, errors="replace").read().splitlines()
    except OSError:
        return {}
    summary = []
    for i, l in enumerate(lines):
        if l.startswith("live run:"):
            summary = lines[i:]
    warn = {}
    for l in lines:
        m = re.match(r"^\S+\s+(WARN|ERROR)\s+(.*)$", l)
        if m:
            k = m.group(1) + " " + re.sub(r"[-+]?[0-9]+(\.[0-9]+)?", "#", m.group(2))
            if k not in warn:
                warn[k] = [0, l]
            warn[k][0] += 1
    return {"summary": summary, "warnings": [{"count": c, "first": first, "pattern": k} for k, (c, first) in warn.items()]}


def start_px4(a, params, rootfs):
    env = dict(os.environ, PX4_SIM_MODEL="sihsim_quadx", PX4_SIMULATOR="sihsim")
    for k, v in params.items():
        env["PX4_PARAM_" + k] = str(v)
    build = os.path.abspath(os.path.join(os.path.dirname(a.px4), ".."))
    return subprocess.Popen(
        [os.path.abspath(a.px4), "-d", "-i", str(a.instance), "-w", rootfs, os.path.join(build, "etc")],
        cwd=rootfs, env=env, stdout=open(os.path.join(a.out, "px4.log"), "w"), stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL, start_new_session=True)


def stop_px4(a, px4, rootfs):
    if px4.poll() is not None:
        return
    shutdown = os.path.join(os.path.dirname(os.path.abspath(a.px4)), "px4-shutdown")
    try:
        subprocess.run([shutdown, "--instance", str(a.instance)], cwd=rootfs, timeout=10,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        px4.wait(10)
    except (subprocess.TimeoutExpired, OSError):
        px4.terminate()
        try:
            px4.wait(10)
        except subprocess.TimeoutExpired:
            px4.kill()
            px4.wait(5)


def print_table(r):
    s = r["scores"]

    def f(x, p=2):
        return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{p}f}"

    def rm(d):
        return f"{f(d['rms'])} / {f(d['max'])}"

    print(f"\n== PX4 SIH, source {r['source']}: RMS / max ==")
    print(f"EKF2 vs truth           horizontal {rm(s['ekf_vs_truth']['horizontal'])} m, vertical {rm(s['ekf_vs_truth']['vertical'])} m, "
          f"horizontal velocity {rm(s['ekf_vs_truth']['horizontal_velocity'])} m/s")
    vs = s["vehicle_vs_setpoint_holds"]
    print(f"vehicle vs setpoint     horizontal {rm(vs['horizontal'])} m, vertical {rm(vs['vertical'])} m")
    for h in vs["per_hold"]:
        print(f"  {h['name']:8s}              horizontal {rm(h['horizontal'])} m, vertical {rm(h['vertical'])} m")
    for lg in s["leg"]:
        if "truth_ned_m" in lg:
            print(f"leg {lg['from']} → {lg['to']}: commanded N {lg['commanded_ned_m'][0]:+.1f} m; truth N {lg['truth_ned_m'][0]:+.3f} "
                  f"E {lg['truth_ned_m'][1]:+.3f} D {lg['truth_ned_m'][2]:+.3f} m; EKF2 N {lg.get('ekf_ned_m', [float('nan')])[0]:+.3f} m")
    o = s["odometry_vs_truth"]
    print(f"ODOMETRY vs truth       horizontal {rm(o['horizontal'])} m, vertical {rm(o['vertical'])} m, "
          f"{f(o['rate_hz'], 1)} Hz, quality min {o['quality_min']}")
    for ax, d in o["per_axis"].items():
        print(f"  {ax}  pos RMS {f(d['pos_rms_m'], 3)} m (σ {f(d['pos_sigma_mean_m'], 3)}, in 2σ {f(d['pos_within_2sigma'])})   "
              f"vel RMS {f(d['vel_rms_mps'], 3)} m/s (σ {f(d['vel_sigma_mean_mps'], 3)}, in 2σ {f(d['vel_within_2sigma'])})")
    rs = s["resets"]
    def steps(k):
        v = [c for _, c in rs[k]]
        return f"{rs['n_' + k]} values {v[:8]}{' …' if len(v) > 8 else ''}"
    print(f"resets: EKF2 LOCAL_POSITION_NED jumps {rs['n_ekf_local_position_jumps']}; PX4 ODOMETRY reset_counter "
          f"{steps('px4_odometry_reset_counter_changes')}; mavnav reset_counter {steps('mavnav_odometry_reset_counter_changes')}")
    m = r.get("mavnav_summary_json") or {}
    print(f"mavnav: latency p50/p99 {m.get('latency_ms_p50')}/{m.get('latency_ms_p99')} ms, autopilot clock "
          f"{m.get('autopilot_clock_rate')}, IMU {m.get('imu_rate_hz')} Hz, rest {m.get('rest_s')} s, jumps {m.get('jumps')}")
    ul = r.get("ulog") or {}
    if "aid_src" in ul:
        print("EKF2 (ulog, in air): " + ", ".join(
            f"{k} fused {f(v['fused_air'])} rejected {f(v['rejected_air'])}" for k, v in ul["aid_src"].items()
            if v["fused_air"] is not None and (v["fused_air"] > 0 or v["rejected_air"] > 0)))
        print(f"  resets {ul.get('local_position_resets')}; vision {ul.get('vision')}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--px4", required=True, help="PX4/build/px4_sitl_default/bin/px4")
    ap.add_argument("--mavnav", default="target/release/mavnav")
    ap.add_argument("--config", default="px4", help="mavnav --config")
    ap.add_argument("--source", choices=["mavnav", "gps"], default="mavnav")
    ap.add_argument("--out", required=True)
    ap.add_argument("--height-m", type=float, default=5.0)
    ap.add_argument("--leg-m", type=float, default=10.0, help="the leg north and back")
    ap.add_argument("--leg-mps", type=float, default=2.0, help="speed of the setpoint along the leg (0: a step)")
    ap.add_argument("--hold-s", type=float, default=30.0, help="the first two holds")
    ap.add_argument("--final-hold-s", type=float, default=15.0)
    ap.add_argument("--min-ground-s", type=float, default=60.0,
                    help="on the ground at least this long after mavnav starts (PX4's timesync converges after 50 s)")
    ap.add_argument("--ready-timeout-s", type=float, default=240.0)
    ap.add_argument("--instance", type=int, default=0,
                    help="PX4 instance (-i): ports 18570+I (GCS), 14540+I (mavnav), 19410+I (SIH truth); MAV_SYS_ID I+1")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="a PX4 parameter over the harness's set (repeatable)")
    a = ap.parse_args()
    a.out = os.path.abspath(a.out)
    os.makedirs(a.out, exist_ok=True)
    rootfs = os.path.join(a.out, "rootfs")
    if os.path.exists(rootfs):
        shutil.rmtree(rootfs)
    os.makedirs(rootfs)
    params = dict(PARAMS["common"], **PARAMS[a.source])
    for kv in a.param:
        k, _, v = kv.partition("=")
        params[k.strip()] = v.strip()
    # The binary may be rebuilt during the flight: run a copy.
    mavnav_bin = os.path.join(a.out, "mavnav")
    shutil.copy2(a.mavnav, mavnav_bin)
    mavnav_sha = hashlib.sha256(open(mavnav_bin, "rb").read()).hexdigest()[:16]
    t0 = time.time()
    px4 = start_px4(a, params, rootfs)
    mavnav = None
    result = {"source": a.source, "params": params, "mavnav_sha256_16": mavnav_sha,
              "mavnav_source": os.path.abspath(a.mavnav), "px4": os.path.abspath(a.px4)}
    f = None
    try:
        gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{18570 + a.instance}", source_system=255)
        sih = mavutil.mavlink_connection(f"udpin:0.0.0.0:{19410 + a.instance}", source_system=255)
        log = open(os.path.join(a.out, "flight.tlog"), "wb")
        f = Flight(gcs, sih, log, t0)
        f.source, f.leg_m = a.source, a.leg_m
        print("waiting for PX4's heartbeat", flush=True)
        start = time.time()
        while f.sysid is None and time.time() - start < 60:
            f.pump(1.0)
            if px4.poll() is not None:
                raise RuntimeError(f"px4 exited ({px4.returncode}): see {a.out}/px4.log")
        if f.sysid is None:
            raise RuntimeError("no HEARTBEAT from PX4 in 60 s")
        mavnav = subprocess.Popen(
            [mavnav_bin, "run", "--connect", f"udpin:0.0.0.0:{14540 + a.instance}", "--config", a.config,
             "--record", os.path.join(a.out, "mavnav_in.tlog"), "--summary-json", os.path.join(a.out, "mavnav_summary.json")],
            stdout=open(os.path.join(a.out, "mavnav.log"), "w"), stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        f.event("mavnav started")
        t_mavnav = time.time()
        for msg_id, hz in [(32, 50), (230, 5), (245, 5), (331, 10), (1, 2)]:  # LPOS, ESTIMATOR_STATUS, EXT_SYS_STATE, ODOMETRY, SYS_STATUS
            f.command(mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)
            f.pump(0.1)
        f.pump(1.0)  # SIH's link learns our address from its first packet: ask from it once PX4 talks on it
        f.command(mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 115, 1e6 / 50, conn=sih)  # HIL_STATE_QUATERNION
        for k in params:
            gcs.mav.param_request_read_send(f.sysid, 1, k.encode(), -1)
            f.pump(0.1)
        f.pump(1.0)
        result["params_read_back"] = {k: f.params.get(k) for k in params}
        bad = {k: (v, f.params.get(k)) for k, v in params.items() if f.params.get(k) is None or abs(float(f.params[k]) - float(v)) > 1e-6}
        if bad:
            print(f"  parameters not as asked (asked, read back): {bad}", flush=True)
        print("waiting for EKF2's horizontal position and mavnav's ODOMETRY", flush=True)
        start = time.time()
        while True:
            f.pump(1.0)
            flags = f.est_flags[-1][1] if f.est_flags else 0
            odom_live = f.last_odom_wall is not None and time.time() - f.last_odom_wall < 1.0
            ready = (flags & EST_POS_HORIZ_REL) and (flags & EST_VEL_HORIZ) and odom_live
            if ready and time.time() - t_mavnav >= a.min_ground_s:
                break
            if time.time() - start > a.ready_timeout_s:
                raise RuntimeError(f"not ready after {a.ready_timeout_s} s: ESTIMATOR_STATUS flags {flags:#x}, "
                                   f"ODOMETRY {'live' if odom_live else 'not coming'}")
            if mavnav.poll() is not None:
                raise RuntimeError(f"mavnav exited ({mavnav.returncode}): see {a.out}/mavnav.log")
        f.event("EKF2 and mavnav ready")
        n0, e0, d_ground = f.ekf_mean(1.0)
        f.setpoint = (n0, e0, d_ground)
        f.pump(1.5)  # setpoints streaming before the switch
        res = f.command_ack(mavutil.mavlink.MAV_CMD_DO_SET_MODE, mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)
        f.event(f"OFFBOARD: {res}")
        # The pre-arm bit is for the current mode (AUTO.LOITER needs a global position): asked in OFFBOARD.
        start = time.time()
        while not f.health_ok:
            f.pump(1.0)
            if time.time() - start > max(60.0, a.ready_timeout_s - (time.time() - t_mavnav)):
                raise RuntimeError(f"pre-arm checks failing in OFFBOARD after {time.time() - start:.0f} s (see statustext)")
        f.event("pre-arm checks pass")
        f.pump(6.0)  # ground time for the frame tie
        n0, e0, d_ground = f.ekf_mean(2.0)
        dT = d_ground - a.height_m
        f.setpoint = (n0, e0, d_ground)
        f.pump(0.5)
        t_up = None
        for attempt in range(5):
            res = f.command_ack(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            if res == mavutil.mavlink.MAV_RESULT_ACCEPTED:
                f.pump(3.0, until=lambda m: f.armed)
            if f.armed:
                t_up = time.time()
                f.event("armed")
                break
            f.event(f"arming refused ({res})")
            f.pump(3.0)
        if t_up is None:
            raise RuntimeError("PX4 did not arm")
        if f.mode != "OFFBOARD":
            f.command_ack(mavutil.mavlink.MAV_CMD_DO_SET_MODE, mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)
        f.move("take-off", (n0, e0, d_ground), (n0, e0, dT), 0.0, timeout=30.0)
        f.hold("hold 1", n0, e0, dT, a.hold_s)
        f.move("leg out", (n0, e0, dT), (n0 + a.leg_m, e0, dT), a.leg_mps)
        f.hold("hold 2", n0 + a.leg_m, e0, dT, a.hold_s)
        f.move("leg back", (n0 + a.leg_m, e0, dT), (n0, e0, dT), a.leg_mps)
        f.hold("hold 3", n0, e0, dT, a.final_hold_s)
        t_land = time.time()
        res = f.command_ack(mavutil.mavlink.MAV_CMD_DO_SET_MODE, mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4, 6)
        f.event(f"AUTO.LAND: {res}")
        if res != 0:
            res = f.command_ack(mavutil.mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, float("nan"), float("nan"), float("nan"), float("nan"))
            f.event(f"NAV_LAND: {res}")
        if res == 0:
            f.setpoint = None
        t_down = None
        start = time.time()
        while time.time() - start < 90:
            if f.setpoint is not None:  # landing refused: down in OFFBOARD
                f.setpoint = (n0, e0, min(d_ground + 1.0, dT + 0.5 * (time.time() - start)))
            f.pump(0.5)
            if not f.armed:
                t_down = time.time()
                f.event("disarmed")
                break
        f.segments.append(("landing", t_land, t_down or time.time()))
        f.airborne = (t_up + 3.0, (t_down or time.time()) - 6.0)
        f.pump(3.0)
        log.close()
        scores, off_ekf, off_odom = score(f)
        result.update({
            "scores": scores,
            "landed": t_down is not None,
            "airborne_s": [round(x - t0, 1) for x in f.airborne],
        })
        plot(f, off_ekf, off_odom, os.path.join(a.out, "flight.png"))
    except Exception as e:
        result["error"] = f"{type(e).__name__}: {e}"
        print(f"flight failed: {result['error']}", flush=True)
    finally:
        if mavnav is not None:
            mavnav.send_signal(signal.SIGINT)
            try:
                mavnav.wait(15)
            except subprocess.TimeoutExpired:
                mavnav.kill()
                mavnav.wait(5)
        time.sleep(2.0)  # the logger closes the .ulg at disarm
        stop_px4(a, px4, rootfs)
    if f is not None:
        result.update({
            "statustext": [[round(t - t0, 1), x] for t, x in f.statustext],
            "events": [[round(t - t0, 1), x] for t, x in f.events],
            "modes": [[round(t - t0, 1), m, armed] for t, m, armed in f.modes],
            "landed_state": [[round(t - t0, 1), LANDED_STATES.get(s, s)] for t, s in f.landed],
            "estimator_status_flags": [[round(t - t0, 1), hex(x)] for t, x in f.est_flags],
            "command_acks": [[round(t - t0, 1), c, r] for t, c, r in f.acks],
        })
    try:
        result["mavnav_summary_json"] = json.load(open(os.path.join(a.out, "mavnav_summary.json")))
    except (OSError, ValueError) as e:
        result["mavnav_summary_json"] = None
        print(f"no mavnav summary JSON: {e}")
    ml = mavnav_log(os.path.join(a.out, "mavnav.log"))
    result["mavnav_summary"] = ml.get("summary")
    result["mavnav_warnings"] = ml.get("warnings")
    try:
        result["ulog"] = ulog_summary(a.out, os.path.join(a.out, "truth.csv"))
    except Exception as e:  # a damaged log must not lose the flight
        result["ulog"] = {"error": f"{type(e).__name__}: {e}"}
    with open(os.path.join(a.out, "flight.json"), "w") as out:
        json.dump(result, out, indent=1, default=float)
    if "scores" in result:
        print_table(result)
    print(f"written: {a.out}/flight.json")
    return 1 if "error" in result else 0


if __name__ == "__main__":
    sys.exit(main())
