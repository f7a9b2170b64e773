"""Re-allocation of a control law's moments to the healthy corners (issue 18).

A control law (the PID, the feedforward, the virtual anti-roll bar) commands
four rocker torques ``T_i`` [N m]. Through the PALS leverage each is a vertical
force on the body at its corner, ``F_i = beta(s_i) T_i`` [N] (up positive,
``s_i`` the suspension compression, ``VehicleFacts.beta``). With the corners at
``x = +a`` (front), ``-b`` (rear) and ``y = +t/2`` (left), ``-t/2`` (right) of
the mass centre (x forward, y left, z up; roll positive right side down, pitch
positive nose up), the four forces are four generalised forces on the body::

    heave  H = F_FL + F_FR + F_RL + F_RR                        [N]
    roll   R = t_f/2 (F_FL - F_FR) + t_r/2 (F_RL - F_RR)         [N m]
    pitch  P = a (F_FL + F_FR) - b (F_RL + F_RR)                 [N m]
    warp   W = F_FL - F_FR - F_RL + F_RR                         [N]

The laws ask for roll and pitch moments and (by their symmetric corner signs)
no heave; warp is a diagonal load shift that moves the rigid body not at all,
so it is the free degree of freedom. With all four corners healthy the law's
own torques run unchanged. With a corner lost its force is not ours to choose:
it is whatever the failed actuator does (a stuck one's frozen torque, an
active short circuit's damping torque: its measured torque; a silent one's:
unknown, taken as zero). The healthy corners ``S`` then solve

    min_T  sum_k w_k^2 (A_k,S B_S T + A_k,L F_L - g_k)^2,   |T_i| <= limit_i,

with ``A`` the rows (H, R, P) above, ``B_S = diag(beta(s_i))``, ``g`` the
law's own (H, R, P) and ``F_L`` the lost corners' forces: a weighted least
squares of the three body loads, warp left free, inside each corner's torque
limit. With three healthy corners the unconstrained problem is square and met
exactly when the weights are equal: e.g. FL lost, H = P = 0 forces F_FR = 0 and
the whole roll moment onto the rear axle, which can give half of what four
corners give. The weights trade that exactness for roll moment: roll weight 1,
pitch ``PITCH_WEIGHT`` and heave ``HEAVE_LEVER`` (N -> N m) below 1, so a
front corner beside a lost one still pushes, at the price of some heave and
pitch (which the pitch PID, still running, answers), because roll is the axis
the anti-roll bars carried and the rollover margin depends on. The box is
handled by an active set: solve for the free corners, pin the most violating
one at its limit, repeat (at most four passes). A derated corner (``safety.
CornerMonitor.derated``) is a healthy one with a smaller limit: with four in,
the problem has one free direction, warp, and the torque penalty picks the
least torque along it.

Alternatives measured and not taken (the fault table, ``plant_sim.study.faults``,
72 cases, FF-PID-non, with the corner health's 100 ms detection of then;
worse-than-passive count 15 with these weights):

* roll first, lexicographically (the roll moment met exactly up to the
  healthy corners' reach ``sum |t_i/2 beta_i| limit_i``, then the least heave
  and pitch): 14, but the 55 mph fishhook with FL reported 11.57 -> 16.26 deg,
  RL stuck 8.20 -> 9.39 deg (newly worse than the passive 9.00), and the roll
  before the spin-out worse in most fishhook cases (45 mph FL stuck 5.76 ->
  7.22 deg, RL stuck 7.23 -> 7.74 deg): the heave and pitch it spends to meet
  the roll cost more than the roll moment gains;
* the law's own roll distribution kept (front and rear roll moments as two
  rows, i.e. warp pinned to the law's): 13, but the step steer 6 -> 8 (FL open
  4.92 -> 5.24 deg, RL open 4.23 -> 5.07 deg) and the 55 mph fishhook FR stuck
  6.57 -> 12.76 deg: with a corner lost its axle cannot keep its share;
* heavier heave and pitch (``HEAVE_LEVER`` 0.5, ``PITCH_WEIGHT`` 1): 22.

Pure, SI units.
"""

from __future__ import annotations

HEAVE_LEVER = 0.25        # [m] heave residual weight: 1 N of heave counts like 0.25 N m of roll moment (assumed; of
                          # those the fault table measured, the best: module doc)
PITCH_WEIGHT = 0.5        # pitch moment residual weight against roll's 1 (assumed: roll first, see above)
REGULARISATION = 1e-9     # relative torque penalty: a unique answer when a corner does not affect any row


def _rows(facts):
    """Rows (H, R, P) of the force -> body-load map, per corner (FL, FR, RL, RR), weighted."""
    a, b, tf, tr = facts.a_front, facts.b_rear, facts.track_front / 2.0, facts.track_rear / 2.0
    return ((HEAVE_LEVER, HEAVE_LEVER, HEAVE_LEVER, HEAVE_LEVER),
            (tf, -tf, tr, -tr),
            (PITCH_WEIGHT * a, PITCH_WEIGHT * a, -PITCH_WEIGHT * b, -PITCH_WEIGHT * b))


def body_loads(facts, heights, torques) -> tuple[float, float, float, float]:
    """(heave [N], roll [N m], pitch [N m], warp [N]) of corner ``torques`` [N m]
    at suspension compressions ``heights`` [m]."""
    f = [facts.beta(heights[i]) * torques[i] for i in range(4)]
    a, b, tf, tr = facts.a_front, facts.b_rear, facts.track_front / 2.0, facts.track_rear / 2.0
    return (f[0] + f[1] + f[2] + f[3], tf * (f[0] - f[1]) + tr * (f[2] - f[3]),
            a * (f[0] + f[1]) - b * (f[2] + f[3]), f[0] - f[1] - f[2] + f[3])


def _solve(m, v):
    """Solve the small symmetric positive definite system ``m x = v`` (Gaussian elimination)."""
    n = len(v)
    m = [row[:] + [v[i]] for i, row in enumerate(m)]
    for c in range(n):
        p = max(range(c, n), key=lambda r: abs(m[r][c]))
        m[c], m[p] = m[p], m[c]
        for r in range(c + 1, n):
            k = m[r][c] / m[c][c]
            for j in range(c, n + 1):
                m[r][j] -= k * m[c][j]
    x = [0.0] * n
    for r in range(n - 1, -1, -1):
        x[r] = (m[r][n] - sum(m[r][j] * x[j] for j in range(r + 1, n))) / m[r][r]
    return x


def allocate(facts, heights, desired, lost, lost_torque, limits) -> tuple:
    """The torques [N m] of the healthy corners that best give the body loads of
    ``desired`` (the law's four torques), with the corners of ``lost`` (a set of
    indices) producing ``lost_torque[i]`` [N m] whatever we command (their own
    commands are zero); within ``limits`` [N m] per corner."""
    rows = _rows(facts)
    beta = [facts.beta(heights[i]) for i in range(4)]
    target = []
    for row in rows:
        want = sum(row[i] * beta[i] * desired[i] for i in range(4))
        have = sum(row[i] * beta[i] * lost_torque[i] for i in lost)
        target.append(want - have)
    cols = {i: [row[i] * beta[i] for row in rows] for i in range(4) if i not in lost}
    out = [0.0] * 4
    fixed: dict[int, float] = {}
    for _ in range(4):
        free = [i for i in cols if i not in fixed]
        if not free:
            break
        resid = [target[k] - sum(cols[i][k] * fixed[i] for i in fixed) for k in range(3)]
        scale = max(sum(c * c for c in cols[i]) for i in free)
        m = [[sum(cols[i][k] * cols[j][k] for k in range(3)) + (REGULARISATION * scale if i == j else 0.0)
              for j in free] for i in free]
        x = _solve(m, [sum(cols[i][k] * resid[k] for k in range(3)) for i in free])
        worst = max(free, key=lambda i: abs(x[free.index(i)]) - limits[i])
        v = x[free.index(worst)]
        if abs(v) <= limits[worst]:
            for i, xi in zip(free, x):
                out[i] = xi
            break
        fixed[worst] = limits[worst] if v > 0 else -limits[worst]
    for i, v in fixed.items():
        out[i] = v
    return tuple(out)
