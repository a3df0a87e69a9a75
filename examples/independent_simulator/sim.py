"""An independent 2-D robot simulator (numpy only; imports nothing from chronoception).

World (written down on 2026-12-24, before any of this code or any run: README.md here):
  walled 14 x 14 m room; per seed 8 static convex polygons (rectangles and triangles,
  sides / extents 0.3-1.2 m, random orientation) placed at random without overlap and
  clear of the robot's start; 5 moving discs r = 0.25 m at 0.5 m/s bouncing (specular)
  off walls and polygons (not off each other or the robot);
  LIDAR: 360 beams, 1 deg apart, full circle, 20 Hz, range_max 10 m, Gaussian noise
  sd 1 cm, no return within range_max -> NaN; the robot's body is not in the scene.
  Beam convention: beam i at angle -pi + i * 2 pi / 360 in the robot frame, counter-
  clockwise from ahead (beam 0 points straight back, beam 180 straight ahead), so
  angle_min = -pi, angle_max = -pi + 359 * (2 pi / 360) = pi - pi / 180.
  Robot: unicycle, r = 0.2 m, gap following from the latest scan at 10 Hz:
  widest circular run of beams reading > 1.5 m (NaN counts as open), head for its middle
  beam; v = clip(min(v_top, 0.4 (front - 0.4)), 0, inf), front = min range of the beams
  within +-15 deg of ahead (NaN = range_max); omega = clip(1.5 * heading error, +-1.5).
  Each set-point is executed as set-point x (1 + 0.05 N(0,1)) (independently for v and
  omega, drawn once per set-point) through a first-order lag (tau 0.15 s), integrated at
  100 Hz; a step whose new position would overlap a wall, polygon or disc is not taken
  (the base's linear speed is set to 0; turning continues).
  Log per scan: timestamp, ranges [360], command = the last set-point issued before the
  scan (the set-point computed from a scan is issued just after it).
"""

from __future__ import annotations

import math

import numpy as np

ROOM = 14.0
N_BEAMS = 360
ANGLE_MIN = -math.pi
ANGLE_INC = 2 * math.pi / N_BEAMS
ANGLE_MAX = ANGLE_MIN + (N_BEAMS - 1) * ANGLE_INC
RANGE_MAX = 10.0
RANGE_NOISE = 0.01
SCAN_HZ = 20
CTRL_HZ = 10
SIM_HZ = 100
ROBOT_R = 0.2
DISC_R = 0.25
DISC_SPEED = 0.5
N_DISCS = 5
N_POLYS = 8
LAG_TAU = 0.15
CMD_NOISE = 0.05
GAP_RANGE = 1.5
V_TOP = 0.6
V_GAIN = 0.4
FRONT_STOP = 0.4
W_GAIN = 1.5
W_MAX = 1.5
FRONT_HALF_DEG = 15
WARMUP_S = 10.0

BEAM_ANGLES = ANGLE_MIN + ANGLE_INC * np.arange(N_BEAMS)
FRONT_BEAMS = np.abs(BEAM_ANGLES) <= math.radians(FRONT_HALF_DEG) + 1e-9


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def make_layout(rng: np.random.Generator, start: np.ndarray):
    """8 convex polygons (CCW vertex arrays), non-overlapping (bounding circles apart)."""
    polys: list[np.ndarray] = []
    centres: list[np.ndarray] = []
    radii: list[float] = []
    tries = 0
    while len(polys) < N_POLYS:
        tries += 1
        if tries > 100000:
            raise RuntimeError("layout failed")
        if rng.random() < 0.5:  # rectangle w x h
            w, h = rng.uniform(0.3, 1.2, 2)
            v = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
        else:  # triangle: base b, height h, apex offset along the base
            b, h = rng.uniform(0.3, 1.2, 2)
            a = rng.uniform(0.0, b)
            v = np.array([[0.0, 0.0], [b, 0.0], [a, h]])
            v = v - v.mean(axis=0)
        phi = rng.uniform(0, 2 * math.pi)
        rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
        v = v @ rot.T
        rad = float(np.max(np.hypot(v[:, 0], v[:, 1])))
        c = rng.uniform(0.5 + rad, ROOM - 0.5 - rad, 2)
        if np.hypot(*(c - start)) < rad + ROBOT_R + 0.5:
            continue
        if any(np.hypot(*(c - c2)) < rad + r2 + 0.1 for c2, r2 in zip(centres, radii, strict=True)):
            continue
        polys.append(v + c)
        centres.append(c)
        radii.append(rad)
    return polys


class World:
    def __init__(self, seed: int, v_top: float = V_TOP):
        self.rng = np.random.default_rng(seed)
        self.v_top = v_top
        rng = self.rng
        self.pose = np.array([ROOM / 2, ROOM / 2, rng.uniform(-math.pi, math.pi)])
        self.polys = make_layout(rng, self.pose[:2])
        # all segments: walls + polygon edges
        A, B, pid = [], [], []
        corners = np.array([[0, 0], [ROOM, 0], [ROOM, ROOM], [0, ROOM]], float)
        for i in range(4):
            A.append(corners[i])
            B.append(corners[(i + 1) % 4])
            pid.append(-1)
        for k, p in enumerate(self.polys):
            for i in range(len(p)):
                A.append(p[i])
                B.append(p[(i + 1) % len(p)])
                pid.append(k)
        self.segA = np.array(A)
        self.segD = np.array(B) - self.segA
        self.pid = np.array(pid)
        pe = self.pid >= 0
        self.pA, self.pD, self.ppid = self.segA[pe], self.segD[pe], self.pid[pe]
        self.pLen2 = np.sum(self.pD**2, axis=1)
        # discs
        dc = []
        while len(dc) < N_DISCS:
            c = rng.uniform(DISC_R + 0.1, ROOM - DISC_R - 0.1, 2)
            if np.hypot(*(c - self.pose[:2])) < ROBOT_R + DISC_R + 1.0:
                continue
            if self._poly_dist(c[None])[0] < DISC_R + 0.05:
                continue
            if any(np.hypot(*(c - c2)) < 2 * DISC_R + 0.05 for c2 in dc):
                continue
            dc.append(c)
        self.dc = np.array(dc)
        ang = rng.uniform(0, 2 * math.pi, N_DISCS)
        self.dv = DISC_SPEED * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        # base state
        self.v_act = 0.0
        self.w_act = 0.0
        self.target = (0.0, 0.0)
        self.setpoint = (0.0, 0.0)
        self.n_blocked = 0

    # ---------------------------------------------------------------- geometry
    def _poly_closest(self, q):
        """q [P,2]: (distance to nearest polygon (0 inside), closest point [P,2])."""
        w = q[:, None, :] - self.pA[None]  # [P,E,2]
        s = np.clip(np.sum(w * self.pD[None], axis=2) / self.pLen2[None], 0.0, 1.0)
        cp = self.pA[None] + s[..., None] * self.pD[None]
        d = np.hypot(q[:, None, 0] - cp[..., 0], q[:, None, 1] - cp[..., 1])
        j = np.argmin(d, axis=1)
        dmin = d[np.arange(len(q)), j]
        # inside test: CCW polygons -> cross(D, w) >= 0 for every edge (make orientation-free)
        cr = _cross(self.pD[None], w)  # [P,E]
        inside = np.zeros(len(q), bool)
        for k in range(len(self.polys)):
            m = self.ppid == k
            c = cr[:, m]
            inside |= np.all(c >= 0, axis=1) | np.all(c <= 0, axis=1)
        dmin = np.where(inside, 0.0, dmin)
        return dmin, cp[np.arange(len(q)), j]

    def _poly_dist(self, q):
        return self._poly_closest(q)[0]

    def _robot_free(self, p):
        if p[0] < ROBOT_R or p[0] > ROOM - ROBOT_R or p[1] < ROBOT_R or p[1] > ROOM - ROBOT_R:
            return False
        if np.min(np.hypot(self.dc[:, 0] - p[0], self.dc[:, 1] - p[1])) < ROBOT_R + DISC_R:
            return False
        return bool(self._poly_dist(p[None])[0] >= ROBOT_R)

    # ---------------------------------------------------------------- sensing
    def scan(self):
        x, y, th = self.pose
        ang = th + BEAM_ANGLES
        u = np.stack([np.cos(ang), np.sin(ang)], axis=1)  # [B,2]
        o = np.array([x, y])
        w = self.segA - o  # [S,2]
        den = u[:, None, 0] * self.segD[None, :, 1] - u[:, None, 1] * self.segD[None, :, 0]  # [B,S]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (
                w[None, :, 0] * self.segD[None, :, 1] - w[None, :, 1] * self.segD[None, :, 0]
            ) / den
            s = (w[None, :, 0] * u[:, None, 1] - w[None, :, 1] * u[:, None, 0]) / den
        ok = (np.abs(den) > 1e-12) & (t > 0) & (s >= 0) & (s <= 1)
        t = np.where(ok, t, np.inf)
        r = np.min(t, axis=1)
        # discs
        wc = self.dc - o  # [C,2]
        b = u @ wc.T  # [B,C]
        c2 = np.sum(wc**2, axis=1)[None] - DISC_R**2
        disc = b * b - c2
        with np.errstate(invalid="ignore"):
            sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
        t1 = b - sq
        t1 = np.where(c2 < 0, b + sq, t1)  # origin inside a disc
        t1 = np.where((disc >= 0) & (t1 > 0), t1, np.inf)
        r = np.minimum(r, np.min(t1, axis=1))
        out = r + RANGE_NOISE * self.rng.standard_normal(N_BEAMS)
        out[r > RANGE_MAX] = np.nan
        return out

    # ---------------------------------------------------------------- control
    def control(self, ranges):
        open_ = ~(ranges <= GAP_RANGE)  # NaN (no return) counts as open
        front = np.nanmin(np.where(np.isnan(ranges[FRONT_BEAMS]), RANGE_MAX, ranges[FRONT_BEAMS]))
        v = min(self.v_top, V_GAIN * (front - FRONT_STOP))
        v = max(v, 0.0)
        if open_.all() or not open_.any():
            err = 0.0
        else:
            # rotate so that index 0 is closed, then runs are non-wrapping
            k0 = int(np.argmin(open_))
            o = np.roll(open_, -k0)
            d = np.diff(np.concatenate([[0], o.astype(np.int8), [0]]))
            starts = np.flatnonzero(d == 1)
            ends = np.flatnonzero(d == -1)  # exclusive
            lens = ends - starts
            j = int(np.argmax(lens))
            mid = (starts[j] + ends[j] - 1) / 2.0 + k0
            err = ANGLE_MIN + ANGLE_INC * mid
            err = (err + math.pi) % (2 * math.pi) - math.pi
        w = float(np.clip(W_GAIN * err, -W_MAX, W_MAX))
        return v, w

    # ---------------------------------------------------------------- dynamics
    def _step_discs(self, dt):
        q = self.dc + self.dv * dt
        for ax in (0, 1):
            lo = q[:, ax] < DISC_R
            hi = q[:, ax] > ROOM - DISC_R
            self.dv[lo, ax] = np.abs(self.dv[lo, ax])
            self.dv[hi, ax] = -np.abs(self.dv[hi, ax])
        dmin, cp = self._poly_closest(q)
        hit = dmin < DISC_R
        if hit.any():
            for i in np.flatnonzero(hit):
                n = q[i] - cp[i]
                nn = math.hypot(*n)
                n = (
                    n / nn
                    if nn > 1e-9
                    else (q[i] - self.dc[i]) / max(1e-9, math.hypot(*(q[i] - self.dc[i])))
                )
                vn = float(self.dv[i] @ n)
                if vn < 0:
                    self.dv[i] = self.dv[i] - 2 * vn * n
        wall_hit = (q < DISC_R) | (q > ROOM - DISC_R)
        move = ~(hit | wall_hit.any(axis=1))
        self.dc[move] = q[move]

    def _step_robot(self, dt):
        a = 1.0 - math.exp(-dt / LAG_TAU)
        self.v_act += a * (self.target[0] - self.v_act)
        self.w_act += a * (self.target[1] - self.w_act)
        x, y, th = self.pose
        thm = th + 0.5 * self.w_act * dt
        nx = x + self.v_act * math.cos(thm) * dt
        ny = y + self.v_act * math.sin(thm) * dt
        if self.v_act != 0.0 and not self._robot_free(np.array([nx, ny])):
            self.v_act = 0.0
            nx, ny = x, y
            self.n_blocked += 1
        self.pose = np.array([nx, ny, th + self.w_act * dt])

    def run(self, duration: float, warmup: float = WARMUP_S):
        """Simulate warmup + duration; return the log of the recorded part."""
        dt = 1.0 / SIM_HZ
        n_ticks = round((warmup + duration) * SIM_HZ)
        n_warm = round(warmup * SIM_HZ)
        per_scan = SIM_HZ // SCAN_HZ
        per_ctrl = SIM_HZ // CTRL_HZ
        ts, R, C, P = [], [], [], []
        for k in range(n_ticks + 1):
            if k % per_scan == 0:
                ranges = self.scan()
                if k >= n_warm:
                    ts.append((k - n_warm) * dt)
                    R.append(ranges)
                    C.append(self.setpoint)  # the last set-point issued before this scan
                    P.append(self.pose.copy())
                if k % per_ctrl == 0:
                    v, w = self.control(ranges)
                    self.setpoint = (v, w)
                    e = 1.0 + CMD_NOISE * self.rng.standard_normal(2)
                    self.target = (v * e[0], w * e[1])
            if k == n_ticks:
                break
            self._step_discs(dt)
            self._step_robot(dt)
        return {
            "t": np.array(ts),
            "ranges": np.array(R),
            "commands": np.array(C, float),
            "pose": np.array(P),
            "lidar": np.array([ANGLE_MIN, ANGLE_MAX, RANGE_MAX]),
        }


def simulate(seed: int, duration: float, v_top: float = V_TOP):
    w = World(seed, v_top=v_top)
    log = w.run(duration)
    log["polys"] = np.array(
        [np.pad(p, ((0, 4 - len(p)), (0, 0)), constant_values=np.nan) for p in w.polys]
    )
    log["n_blocked"] = np.array(w.n_blocked)
    return log


def load_or_run(path, seed, duration, v_top=V_TOP):
    import os

    if os.path.exists(path):
        z = np.load(path)
        return {k: z[k] for k in z.files}
    log = simulate(seed, duration, v_top)
    np.savez_compressed(path, **log)
    return log


if __name__ == "__main__":
    import sys
    import time

    seed = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
    dur = float(sys.argv[2]) if len(sys.argv) > 2 else 300.0
    t0 = time.time()
    log = simulate(seed, dur)
    print(f"seed {seed} {dur:.0f} s simulated in {time.time() - t0:.1f} s; frames {len(log['t'])}")
    p = log["pose"]
    step = np.hypot(np.diff(p[:, 0]), np.diff(p[:, 1]))
    cmd = log["commands"]
    print(
        f"path length {step.sum():.1f} m, mean |v| cmd {np.mean(cmd[:, 0]):.3f}, "
        f"mean |w| cmd {np.mean(np.abs(cmd[:, 1])):.3f}, share v_cmd=0 "
        f"{np.mean(cmd[:, 0] == 0):.3f}, blocked ticks {int(log['n_blocked'])}"
    )
    ranges = log["ranges"]
    print(f"NaN share {np.mean(np.isnan(ranges)):.3f}, min range {np.nanmin(ranges):.3f}")
