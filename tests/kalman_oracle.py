"""The test oracle of palsctl.estimation.kalman: the filter's predict/update
done by filterpy's ``KalmanFilter`` (the library the estimator was first built
on), as the daemon ran it before its hot path became plain numpy.

``on_filterpy(kf)`` makes estimator ``kf`` run its predict/update on filterpy,
over its own arrays: the interpreted kernel's ``update`` (the rest of the
cycle as the daemon runs it) with ``cycle`` replaced by ``filterpy_cycle``
(``kalman_kernel.cycle``'s signature, its work space unused). The process-noise
shaping is restated here from the model's definition (kalman.py's docstring and
constants), so a change to the kernel's is caught too."""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import KalmanFilter

from palsctl.estimation import kalman_kernel, kalman_layout as K
from source_first import interpreted


def on_filterpy(kf):
    """Estimator ``kf``, its predict/update replaced by ``filterpy_cycle``."""
    oracle = interpreted(kalman_kernel)
    oracle.cycle = filterpy_cycle
    kf.run_kernel(oracle.update, interpreted=True)
    return kf


def filterpy_cycle(v, dt, cf, cr, mass, x, P, F, G, u, q_density, meas_cov, H, z, *work):
    kf = KalmanFilter(dim_x=K.N, dim_z=4)
    kf.x, kf.P = x.reshape(K.N, 1).copy(), P.copy()
    vyr = x[K.VY] * x[K.R]
    kf.predict(u=u.reshape(2, 1), B=G, F=F, Q=np.zeros((K.N, K.N)))      # x = F x + G u, P = F P F'
    xp = kf.x[:, 0]
    xp[K.VX] += vyr * dt
    q = q_density.copy()
    q[K.VX] = (math.sqrt(q_density[K.VX]) + K.VX_NOISE_PER_VR * abs(xp[K.R] * v)) ** 2
    q[K.DY] *= 1.0 + (((cf * xp[K.AF] + cr * xp[K.AR]) / mass + xp[K.DY]) / K.AY_LINEAR) ** 2
    q[K.AX] *= 1.0 + ((u[1] + xp[K.DX] - xp[K.AX]) / K.AX_TRANSIENT) ** 2
    kf.P = kf.P + np.diag(q * dt)
    kf.update(z.reshape(4, 1), R=meas_cov.copy(), H=H)
    x[:], P[:, :] = kf.x[:, 0], kf.P
    return kf.mahalanobis ** 2
