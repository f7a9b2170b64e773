"""The control laws and the gate as object code, before issue 19 compiled them
(palsctl.control.law_kernel): the reference that tests/test_law_kernel.py
holds the kernels' wrappers to, and the "before" of benchmarks/law_speed.py.
Copied from palsctl/control/{pid,controller,feedforward,virtual_arb,gate}.py at
f03e0ce; nothing in palsctl imports it."""

from __future__ import annotations

import math

SIGNS = ((1.0, 1.0, 0.0, 0.0), (0.0, 0.0, -1.0, -1.0), (1.0, -1.0, 0.0, 0.0), (0.0, 0.0, 1.0, -1.0))
ZERO4 = (0.0, 0.0, 0.0, 0.0)


class AttitudePID:
    def __init__(self, gains):
        self.gains = gains
        self.reset()

    def reset(self) -> None:
        self.integral = [0.0, 0.0, 0.0, 0.0]
        self.rate_f = [0.0, 0.0]
        self._started = False

    def update(self, pitch, roll, pitch_rate, roll_rate, dt, saturated):
        if not self._started:
            self.rate_f = [pitch_rate, roll_rate]
            self._started = True
        a_pitch = 1.0 - math.exp(-2.0 * math.pi * self.gains.pitch.d_filter_hz * dt)
        a_roll = 1.0 - math.exp(-2.0 * math.pi * self.gains.roll.d_filter_hz * dt)
        self.rate_f[0] += a_pitch * (pitch_rate - self.rate_f[0])
        self.rate_f[1] += a_roll * (roll_rate - self.rate_f[1])
        angles = (pitch, pitch, roll, roll)
        rates = (self.rate_f[0], self.rate_f[0], self.rate_f[1], self.rate_f[1])
        gp, gr = self.gains.pitch, self.gains.roll
        gains = (gp, gp, gr, gr)
        out = [0.0, 0.0, 0.0, 0.0]
        for loop in range(4):
            g = gains[loop]
            signs = SIGNS[loop]
            push = -angles[loop]
            blocked = any(saturated) and any(saturated[i] * signs[i] * push > 0 for i in range(4))
            if not blocked:
                self.integral[loop] += angles[loop] * dt
            u = -(g.kp * angles[loop] + g.ki * self.integral[loop] + g.kd * rates[loop])
            for i in range(4):
                out[i] += signs[i] * u
        return out


def beta(facts, s):
    return facts.beta0 + facts.beta1 * s + facts.beta2 * s * s


def steady_state_delta_fz(model, ax, ay, speed):
    v = model.v
    dx = -model.kx * ax
    df, dr = model.ky_front * ay, model.ky_rear * ay
    af = 0.5 * v.downforce_front * speed * speed
    ar = 0.5 * v.downforce_rear * speed * speed
    return (dx - df + af, dx + df + af, -dx - dr + ar, -dx + dr + ar)


def fitted_delta_fz(model, ax, ay, speed):
    mirror = ay < 0.0
    a = -ay if mirror else ay
    hi = model.ay_range[1]
    a_c = a if a < hi else hi
    a_extra = a - a_c
    v = model.v
    af = 0.5 * v.downforce_front * speed * speed
    ar = 0.5 * v.downforce_rear * speed * speed
    lat = []
    for c in model.corners:
        c1, c2, c3 = c.ay
        f = a_c * (c1 + a_c * (c2 + a_c * c3))
        slope = c1 + 2 * c2 * a_c + 3 * c3 * a_c * a_c
        lat.append(f + slope * a_extra)
    if mirror:
        lat = [lat[1], lat[0], lat[3], lat[2]]
    c = model.corners
    return (lat[0] + c[0].ax * ax + af, lat[1] + c[1].ax * ax + af,
            lat[2] + c[2].ax * ax + ar, lat[3] + c[3].ax * ax + ar)


class Law:
    """Controller.update's arithmetic: the PID and, with ``delta_fz`` (one of the
    two above with its model), the feedforward through beta. (total, ff, pid)
    or None for inputs that are not all finite."""

    def __init__(self, gains, facts=None, model=None, delta_fz=None):
        self.pid = AttitudePID(gains)
        self.facts, self.model, self.delta_fz = facts, model, delta_fz

    def update(self, m, accel, dt, saturated):
        if not math.isfinite(sum(m)):
            return None
        pid = tuple(self.pid.update(m.pitch, m.roll, m.pitch_rate, m.roll_rate, dt, saturated))
        ff = ZERO4
        if self.model is not None:
            ax, ay = accel
            if math.isfinite(ax) and math.isfinite(ay):
                df = self.delta_fz(self.model, ax, ay, m.vehicle_speed)
                s = (m.height_fl, m.height_fr, m.height_rl, m.height_rr)
                ff = tuple(df[i] / beta(self.facts, s[i]) for i in range(4))
        return tuple(ff[i] + pid[i] for i in range(4)), ff, pid


def bar_torques(facts, stiffness, heights):
    out = []
    for axle, track in ((0, facts.track_front), (1, facts.track_rear)):
        s_l, s_r = heights[2 * axle], heights[2 * axle + 1]
        force = stiffness[axle] * (s_l - s_r) / (track * track)
        out += [force / beta(facts, s_l), -force / beta(facts, s_r)]
    return tuple(out)


def gate(proposed, scale, limits, last, max_step):
    ok = True
    if not 0.0 <= scale <= 1.0:
        scale, ok = 0.0, False
    out = []
    sat = []
    for i in range(4):
        v = proposed[i]
        if not math.isfinite(v):
            v, ok = 0.0, False
        lim = limits[i]
        if v > lim:
            v, s = lim, 1
        elif v < -lim:
            v, s = -lim, -1
        else:
            s = 0
        sat.append(s)
        v *= scale
        p = last[i]
        v = p + max_step if v > p + max_step else p - max_step if v < p - max_step else v
        out.append(lim if v > lim else -lim if v < -lim else v)
    return tuple(out), ok, tuple(sat)


def crossfade(w, new, old):
    return new if w >= 1.0 else tuple(w * n + (1.0 - w) * o for n, o in zip(new, old))
