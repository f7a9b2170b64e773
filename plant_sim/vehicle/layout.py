"""Named layouts of the plant's arrays: state, packed parameters, inputs, outputs.

The model is compiled with numba, which needs plain integer constants; this module
is the one place that gives every index a name. Per-corner quantities occupy
blocks of four consecutive slots in the corner order of the bus contract
(``palsctl.contract``: FL, FR, RL, RR, from the DBC); ``CORNERS`` is that order.
"""

from palsctl.contract import contract

CORNERS: tuple[str, ...] = contract().corners
N_CORNERS = 4
if len(CORNERS) != N_CORNERS:
    raise ImportError(f"the bus contract has {len(CORNERS)} corners, the plant {N_CORNERS}")

# --- vehicle state x -------------------------------------------------------------
X, Y, PSI = 0, 1, 2          # world position [m] and yaw [rad]
VX, VY, R = 3, 4, 5          # yaw-frame velocity of the reference point [m/s], yaw rate [rad/s]
Z, VZ = 6, 7                 # sprung heave from design height [m], rate [m/s]
PHI, DPHI = 8, 9             # roll [rad] (right side down +), roll rate [rad/s]
THETA, DTHETA = 10, 11       # pitch [rad] (nose up +), pitch rate [rad/s]
ZU = 12                      # 4 x wheel-centre height above ground [m]
VZU = 16                     # 4 x its rate [m/s]
OMEGA = 20                   # 4 x wheel spin [rad/s]
KAPPA = 24                   # 4 x relaxed longitudinal slip ratio [-]
ALPHA = 28                   # 4 x relaxed lateral slip (tan of slip angle) [-]
N_STATE = 32

STATE_NAMES = (
    ["x", "y", "psi", "vx", "vy", "yaw_rate", "z", "vz", "roll", "roll_rate", "pitch", "pitch_rate"]
    + [f"zu_{c}" for c in CORNERS] + [f"vzu_{c}" for c in CORNERS]
    + [f"omega_{c}" for c in CORNERS] + [f"kappa_{c}" for c in CORNERS]
    + [f"alpha_{c}" for c in CORNERS]
)

# --- actuator state act[corner, k] ---------------------------------------------------
A_ID, A_IQ = 0, 1            # d/q currents [A]
A_XD, A_XQ = 2, 3            # PI integrator states [V]
A_TEMP = 4                   # winding temperature [degC]
A_TFO = 5                    # first-order model's torque [N m]
A_MODE = 6                   # inverter mode (INV_*), set by the plant from faults and command timeouts
A_STUCK = 7                  # the torque reference a stuck inverter holds [N m]
A_FAIL_SAFE = 8              # this corner's configured fail-safe (INV_SHORT or INV_OPEN)
A_TRIPPED = 9                # 1 while an over-current trip holds the inverter in its fail-safe
A_TRIPS = 10                 # over-current trips since the start (a trip and its restart can fall in one step)
N_ACT = 11

ACT_NONE, ACT_PMSM, ACT_FIRST_ORDER = 0, 1, 2

# inverter modes (act[corner, A_MODE]): see plant_sim.vehicle.faults
INV_RUN = 0                  # current control follows the torque command
INV_SHORT = 1                # active short circuit: all three phases shorted, v_d = v_q = 0
INV_OPEN = 2                 # all switches off (free-wheeling): no current
INV_STUCK = 3                # the current reference is frozen at A_STUCK
# A_MODE is the mode the plant asks for (faults, command timeout); an over-current
# trip (A_TRIPPED) overrides it with A_FAIL_SAFE inside the compiled drive model.

# --- inputs u ----------------------------------------------------------------------
U_STEER = 0                  # steering-wheel angle [rad]
U_THROTTLE = 1               # 0..1
U_BRAKE = 2                  # 0..1
N_INPUT = 3

# --- packed parameters p ---------------------------------------------------------------
P_G = 0
P_MS = 1                     # sprung mass [kg]
P_M = 2                      # total mass [kg]
P_HPHI = 3                   # sprung CG above the roll axis [m]
P_HTHETA = 4                 # sprung CG above the pitch centre [m]
P_IXX = 5
P_IYY = 6
P_IZZ = 7
P_HPC = 8                    # pitch centre height [m]
P_DRAG = 9                   # 0.5 rho Cd A [kg/m]
P_STEER_RATIO = 10
P_FZ0 = 11
P_MUX = 12
P_MUY = 13
P_PDY2 = 14
P_CX = 15
P_CY = 16
P_EX = 17
P_EY = 18
P_KX = 19
P_PKY1 = 20
P_PKY2 = 21
P_RBX1 = 22
P_RBY1 = 23
P_RBX2 = 24
P_RBY2 = 25
P_SIGX = 26
P_SIGY = 27
P_FRR = 28
P_TDRIVE = 29
P_PDRIVE = 30
P_ABS_ON = 31
P_ABS_OFF = 32
P_CREEP = 33
P_ACT_MODEL = 34             # ACT_NONE / ACT_PMSM / ACT_FIRST_ORDER
P_GEAR = 35
P_BETA0 = 36
P_BETA1 = 37
P_BETA2 = 38
P_POLES = 39
P_FLUX = 40
P_RPH = 41
P_LD = 42
P_LQ = 43
P_VDC = 44
P_KP_I = 45                  # current PI proportional gain [V/A]
P_KI_I_D = 46                # d-axis integral gain [V/(A s)]
P_KI_I_Q = 47                # q-axis integral gain [V/(A s)]
P_DT_PWM = 48                # current-controller period [s]
P_TRACK_BW = 49              # first-order torque model bandwidth [rad/s]
P_TAMB = 50
P_TAU_TH = 51
P_TMAX = 52
P_TDERATE = 53
P_TCS_ON = 54
P_TCS_OFF = 55
P_TRAIL0 = 56                # pneumatic trail at nominal load and zero slip [m]
P_TRAIL_B = 57               # MF trail slope factor B_t
P_TRAIL_C = 58               # MF trail shape factor C_t
P_TRAIL_E = 59               # MF trail curvature E_t
P_CASTER_TRAIL = 60          # mechanical (caster) trail of the front steering axes [m]
P_STEER_STIFF = 61           # steering stiffness about one front steering axis, wheel held [N m/rad]
P_KVLOW0 = 62                # tyre low-speed damping at standstill, k_Vlow0 [N s/m]
P_VXLOW = 63                 # speed above which the low-speed damping is off, VXLOW [m/s]
P_IMAX = 64                  # drive current limit, phase amplitude [A]
P_ITRIP = 65                 # over-current trip level, phase amplitude [A]
P_VUTIL = 66                 # share of the modulation limit the current references may use
P_FAIL_SAFE = 67             # the vehicle's default fail-safe inverter mode (INV_SHORT / INV_OPEN)
P_NSCALAR = 68

# per-corner blocks (4 slots each)
C_X = P_NSCALAR              # corner x from the CMC [m]
C_Y = C_X + 4                # corner y (left +) [m]
C_MU = C_Y + 4               # unsprung mass [kg]
C_KS = C_MU + 4              # spring wheel rate [N/m]
C_FPRE = C_KS + 4            # spring preload at design height [N]
C_CB = C_FPRE + 4            # damper bump coefficient below the knee [N s/m]
C_CR = C_CB + 4              # damper rebound coefficient below the knee [N s/m]
C_VK = C_CR + 4              # damper knee speed [m/s]
C_HSR = C_VK + 4             # damper high-speed slope ratio
C_GAPB = C_HSR + 4           # bump-stop gap [m]
C_GAPR = C_GAPB + 4          # rebound-stop gap [m]
C_K1 = C_GAPR + 4
C_K3 = C_K1 + 4
C_KARB = C_K3 + 4            # anti-roll bar roll stiffness of this corner's axle [N m/rad]
C_HRC = C_KARB + 4           # roll centre height [m]
C_RW = C_HRC + 4             # loaded (rolling) radius [m]
C_R0 = C_RW + 4              # unloaded tyre radius [m]
C_IW = C_R0 + 4
C_KT = C_IW + 4
C_CT = C_KT + 4
C_TB = C_CT + 4              # brake torque at full pedal [N m]
C_DSHARE = C_TB + 4          # share of total drive torque on this wheel
C_CAD = C_DSHARE + 4         # downforce coefficient [N s^2/m^2]
C_TCONT = C_CAD + 4          # actuator LSS continuous torque [N m]
C_TPEAK = C_TCONT + 4        # actuator LSS peak torque [N m]
C_RTH = C_TPEAK + 4          # winding thermal resistance to ambient [K/W]
N_PARAM = C_RTH + 4

# --- per-step outputs aux ----------------------------------------------------------
O_AX, O_AY, O_AZ = 0, 1, 2   # inertial acceleration of the sprung CG, yaw-frame axes [m/s^2]
O_DDPHI, O_DDTHETA = 3, 4    # roll / pitch accelerations [rad/s^2]
O_DELTA = 5                  # front road-wheel steer angle, mean of the two, compliance included [rad]
O_FZ = 6                     # 4 x tyre vertical force [N]
O_FX = 10                    # 4 x tyre longitudinal force, yaw frame [N]
O_FY = 14                    # 4 x tyre lateral force, yaw frame [N]
O_S = 18                     # 4 x suspension compression [m]
O_DS = 22                    # 4 x compression rate [m/s]
O_TLSS = 26                  # 4 x actuator LSS torque applied [N m]
O_FPALS = 30                 # 4 x PALS force at the wheel [N]
O_ROCKER_RATE = 34           # 4 x rocker rate, extension + [rad/s]
O_PMECH = 38                 # 4 x mechanical power at the LSS [W]
O_PELEC = 42                 # 4 x electrical power drawn from the DC link (negative: regenerated) [W]
O_TLIM = 46                  # 4 x present torque limit [N m]
O_AX_P, O_AY_P = 50, 51      # yaw-frame inertial acceleration of the reference point [m/s^2]
O_PLOSS = 52                 # 4 x copper loss in the windings [W]
O_MODE = 56                  # 4 x inverter mode in force (INV_*, an over-current trip included)
N_AUX = 60
