"""The numbers the Kalman kernel (``palsctl.estimation.kalman_kernel``) and its
Python side (``palsctl.estimation.kalman``) share: the model's state indices
and tuned constants, and the layout of the kernel's parameter and scalar-state
arrays. A plain module, never compiled: the compiled kernel reads these as C
constants (its ``.pxd`` types them), Python as module attributes."""

N = 13                    # states
NZ = 4                    # measurements: gyro yaw rate, IMU ay, IMU ax, wheel speed
NU = 2                    # inputs: road-wheel angle, pedal-map ax
# state indices (kalman.py's model)
VY, R, AF, AR, DY, DR, AYM, RM, AX, DX, AXM, VX, BAX = range(N)

VX_NOISE_PER_VR = 0.1     # extra vx noise density per m/s^2 of v r (unknown vy r)
AX_TRANSIENT = 0.1        # [m/s^2] pedal-map step above which ax's process noise grows, tuned
AY_LINEAR = 2.0           # [m/s^2] scale of the model-error noise's growth with |ay|, tuned
# measurement noise (standard deviations): gyro, IMU ay, IMU ax [rad/s, m/s^2], speed [m/s]
R_STD = (0.01, 0.02, 0.03, 0.03)
SPEED_STD = R_STD[3]      # [m/s] the wheel speed's, before wheel slip
TAU_X = 0.10              # [s] lag of ax behind the pedal maps (drive and brake build-up), tuned
SPEED_NOISE_PER_AX2 = 0.1 # [m/s per (m/s^2)^2] wheel slip under drive and braking (ABS) biases the wheel speed
SPEED_STEP = 0.05         # [m/s] speed change that re-evaluates the discretised model
MIN_SPEED = 3.0           # [m/s] below it the single-track model is evaluated at this speed
DT_MIN, DT_MAX = 1e-4, 0.05   # [s] the cycle's time step is clamped to these
P0 = 0.01                 # the covariance's diagonal at a (re)start
NAN = float("nan")
INF = float("inf")

# --- the parameters ``p`` (estimation.facts.EstimatorFacts, the filter's settings; SI) ----------------------
(P_MASS, P_YAW_INERTIA, P_A, P_B, P_CF, P_CR, P_RELAXATION, P_IMU_LAG, P_DT, P_NIS_LIMIT, P_NIS_WINDOW,
 P_SETTLE_TIME) = range(12)
NP = 12

# --- the scalar state ``s`` -----------------------------------------------------------------------------------
S_STARTED = 0             # 0.0 until the first update after a (re)start
S_T_LAST = 1              # [s] the last update's time
S_NIS = 2                 # the smoothed normalised innovation squared
S_HEALTHY = 3             # 1.0 healthy, 0.0 not
S_SETTLED_AT = 4          # [s] unhealthy until then after a reset (-inf: none)
S_KEYED = 5               # 0.0 until the discretised model was made (F, G below are for S_KEY_V, S_KEY_DT)
S_KEY_V = 6               # [m/s] the speed F and G were made for
S_KEY_DT = 7              # [s] and their period
NS = 8

# --- the output ``out`` -----------------------------------------------------------------------------------------
O_AX, O_AY, O_D2 = 0, 1, 2    # (ax, ay) [m/s^2]; the cycle's normalised innovation squared
NO = 3
