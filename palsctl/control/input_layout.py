"""The numbers the driver-input kernel (``palsctl.control.input_kernel``), the
Kalman kernel and their Python sides share: where the estimators' inputs sit
in the cycle's input vector, and the layout of the driver-input model's
parameter and state arrays. A plain module, never compiled: the compiled
kernels read these as C constants (their ``.pxd`` types them), Python as module
attributes.

The input vector is the rx kernel's ``inp`` (``Receiver.bind_inputs``): the
``palsctl.control.inputs.FIELDS`` in order, SI units. Its indices are written
out here because this module cannot import ``inputs`` (``inputs`` imports the
kernel for the gravity-free accelerations); tests/test_input_kernel.py pins
every one of them to ``FIELDS``."""

G = 9.81                  # [m/s^2]

# --- the input vector (palsctl.control.inputs.FIELDS) the estimators read ---------------------------------
V_ACCEL_X = 0             # specific force, body x [m/s^2]
V_ACCEL_Y = 1             # specific force, body y (left) [m/s^2]
V_YAW_RATE = 5            # [rad/s]
V_ROLL = 6                # right side down + [rad]
V_PITCH = 7               # nose up + [rad]
V_STEER = 12              # steering-wheel angle [rad], left +
V_THROTTLE = 14           # 0..1
V_BRAKE = 15              # 0..1
V_SPEED = 16              # vehicle speed [m/s]
VECTOR = {"accel_x": V_ACCEL_X, "accel_y": V_ACCEL_Y, "yaw_rate": V_YAW_RATE, "roll": V_ROLL, "pitch": V_PITCH,
          "steering_wheel_angle": V_STEER, "throttle": V_THROTTLE, "brake": V_BRAKE, "vehicle_speed": V_SPEED}
N_VECTOR = max(VECTOR.values()) + 1   # the shortest vector the kernels may read (they check no bounds)


def check_vector(v) -> None:
    """Refuse an input vector the compiled kernels would read beyond (they run
    without bounds checks): a 1-D float64 array of at least N_VECTOR values."""
    if v.ndim != 1 or v.dtype.kind != "f" or v.itemsize != 8 or v.shape[0] < N_VECTOR:
        raise ValueError(f"input vector: a float64 array of at least {N_VECTOR} values (FIELDS order), "
                         f"not {v.dtype} {v.shape}")

# --- the driver-input model's parameters ``p`` (control.input_model.InputModelFacts, SI) --------------------
PARAMS = ("steering_ratio", "wheelbase", "understeer", "understeer_cubic", "ay_max", "drive_accel_max",
          "drive_power_per_mass", "brake_accel_max", "drag_per_mass", "rolling_resistance", "lateral_lag")
(P_STEERING_RATIO, P_WHEELBASE, P_UNDERSTEER, P_UNDERSTEER_CUBIC, P_AY_MAX, P_DRIVE_ACCEL_MAX, P_DRIVE_POWER,
 P_BRAKE_ACCEL_MAX, P_DRAG, P_ROLLING, P_LATERAL_LAG) = range(len(PARAMS))
NP = len(PARAMS)

# --- its state ``s`` ----------------------------------------------------------------------------------------
S_AY = 0                  # the lagged lateral estimate [m/s^2]
S_T = 1                   # the time of the last update [s]
S_STARTED = 2             # 0.0 until the first update (which starts the lag at its target)
NS = 3

# --- its output ``out`` -------------------------------------------------------------------------------------
O_AX, O_AY = 0, 1         # [m/s^2]
NO = 2
