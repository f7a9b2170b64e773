"""The multi-objective attitude PID of the paper, eqs. (17)-(19).

Four loops -- pitch front, pitch rear, roll front, roll rear -- each
    u = -(Kp x + Ki int(x) + Kd x_dot)
on the measured angle x (target zero) and the gyro's rate (first-order filtered
at each axis' ``d_filter_hz``: the "filtered derivative"). Corners take (FL, FR, RL, RR):
    pitch:  T1 = T2 = u_pf,   T3 = T4 = -u_pr      (eq. 17)
    roll:   T1 = -T2 = u_rf,  T3 = -T4 = u_rr      (eq. 18)
and the corner torque is their sum (eq. 19). Anti-windup: a loop's integrator
stops whenever integrating would push a corner it drives further into its
torque limit (conditional integration), so it recovers without overshoot. The
limit is the gate's: its saturation flags of the previous cycle come in with
each update (the gate alone saturates, one cycle later is what it knows).
"""

from __future__ import annotations

import math

from .gains import AttitudeGains

# corner signs of each loop: pitch front, pitch rear, roll front, roll rear
SIGNS = (
    (1.0, 1.0, 0.0, 0.0),
    (0.0, 0.0, -1.0, -1.0),
    (1.0, -1.0, 0.0, 0.0),
    (0.0, 0.0, 1.0, -1.0),
)


class AttitudePID:
    def __init__(self, gains: AttitudeGains):
        self.gains = gains
        self.reset()

    def reset(self) -> None:
        self.integral = [0.0, 0.0, 0.0, 0.0]     # of the angle [rad s], per loop
        self.rate_f = [0.0, 0.0]                 # filtered pitch, roll rates
        self._started = False

    def update(self, pitch: float, roll: float, pitch_rate: float, roll_rate: float,
               dt: float, saturated: tuple[int, int, int, int]) -> list[float]:
        """Four corner torques [N m] after ``dt`` [s]. ``saturated[i]`` is +1 / -1
        when corner i's proposal lay beyond its upper / lower limit in the gate
        on the previous cycle (``control.gate``: the flags of the command that
        went out, which every law shares), else 0: the anti-windup's input."""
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
            # direction this loop's integral pushes each corner: sign * (-Ki * x)
            push = -angles[loop]
            blocked = any(saturated) and any(saturated[i] * signs[i] * push > 0 for i in range(4))
            if not blocked:
                self.integral[loop] += angles[loop] * dt
            u = -(g.kp * angles[loop] + g.ki * self.integral[loop] + g.kd * rates[loop])
            for i in range(4):
                out[i] += signs[i] * u
        return out
