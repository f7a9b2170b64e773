"""The numbers that the safety supervisor's kernel (``palsctl.safety_kernel``)
and its Python side (``palsctl.safety``) share: the corner health rules'
figures, the layout of the kernel's arrays (named indices) and the bits it
takes and returns. A plain module, never compiled: the compiled kernel reads
these as C constants (its ``.pxd`` types them), Python as module attributes."""

from .bus import rx_kernel as _RX

NAN = float("nan")        # "none" in a float slot (a time not set); x != x tests for it
INF = float("inf")

# --- the numbers of the corner health rules (palsctl.safety's module doc) --------------------------------
# Healthy tracking on the plant (PMSM, sensors on): the measured torque within 1.3 N m of the 20 ms command
# envelope in the 45 mph fishhook and the ISO step steer; in the 55 mph fishhook, with wheel lift, up to 72 N m
# against the command's direction for < 50 ms (and overshoot to 455 N m, the plant's unbounded-torque defect of
# the physical-actuator issue).
DISAGREE_NM = 50.0        # [N m] outside the command envelope: far above noise (0.3 N m) and lag
DISAGREE_S = 0.1          # [s] for this long: ten Actuator_Status frames, twice the wheel-lift transients
DISAGREE_IMPULSE = 25.0   # [N m s] or sooner, once the excess beyond DISAGREE_NM integrates to this (a corner
                          # stuck against a reversing command: 80 ms after the first frame beyond the bound in the
                          # 45 mph fishhook, the excess growing as the command leaves). Measured (the fault table's
                          # fishhooks): the healthy car's largest 1.7 N m s; a healthy drive beside a stuck one, the
                          # rocker driven past what it can follow, up to 16.8 N m s (measured with DISAGREE_IMPULSE off)
ENVELOPE_FRAMES = 10      # the commands of the last 20 ms: Actuator_Status's 10 ms period and the drive's lag
SILENT_FRAMES = 10        # Actuator_Status frames (100 ms) with a corner's value frozen: it stopped answering
MIN_CORNERS = 2           # fewer healthy corners than this: FAULT (one corner alone mostly heaves the body)
REARM_CLEAR_S = 0.3       # [s] a corner lost by its own OVERCURRENT/SENSOR report is back once its Actuator_Health
                          # has been clear this long: three 100 ms frames after the drive restarted (the DBC's
                          # FaultFL comment: the bit clears on the first frame after a restart with no new trip;
                          # the plant's drive restarts ~40 ms after a trip)
FOREIGN_HOLD = 1.0        # [s] FOREIGN_SENDER stays this long after the last foreign frame
TIMES = 1000              # recent trip (loss) times kept per cause (corner): the configuration's most latch_trips
N_RUNGS = 5               # the contract's modes (palsctl.safety checks)
N_WATCHED = 8             # the watched messages (palsctl.safety.WATCHED)
N_CAUSES = 10             # 8 watched messages, the estimator, a late command
B_ESTIMATOR = 8
B_LATE = 9
N_INPUTS = 21             # the input vector's fields (palsctl.control.inputs.FIELDS; palsctl.safety checks)
LOW32 = (1 << 32) - 1     # the fault bits of a kernel's result (what changed, or the lost causes, above them)

# --- the health report the kernel reads: the rx kernel's summary ``hout`` (palsctl.bus.rx_kernel's H_*/HM_*:
# the invalid messages as bits, the CRC/counter/range totals, then HM_N figures per message); taken from its
# column names (the compiled rx kernel's constants are C values it does not export)
H_INVALID, H_CRC, H_COUNTER, H_RANGE = (_RX.HEALTH_COLUMNS.index(c) for c in
                                        ("invalid_mask", "crc_errors", "counter_errors", "range_errors"))
H_FLAGS = len(_RX.HEALTH_COLUMNS)                  # message k's figures start at H_FLAGS + HM_N * k
HM_N = len(_RX.HEALTH_MESSAGE_COLUMNS)
HM_RANGE = _RX.HEALTH_MESSAGE_COLUMNS.index("range_errors")

# --- the supervisor's int64 array ``si`` ------------------------------------------------------------------
# state
I_STATE, I_RUNG, I_REQUESTED, I_LATCHED, I_LAST_CRC, I_LAST_COUNTER, I_LAST_FOREIGN = range(7)
I_PREV_STATE = 7          # what the cycle changed, for the events: the state and rung before it,
I_PREV_RUNG = 8
I_OUT = 9                 # the causes out (lost or latched) when the rung changed
I_NEW_LATCHED = 10        # the causes latched this cycle
I_WORSE = 11              # the rung change went down the ladder
I_AWAITING = 12           # every lost corner awaits its drive's restart
I_STREAK = 16             # [N_RUNGS] cycles in a row each rung was usable
I_TRIPS = 24              # [N_CAUSES] recent trips of each cause (their times: F_TRIP_T)
# parameters (palsctl.safety writes them)
I_RECOVERY, I_OVERRUN_LIMIT, I_LATCH_TRIPS, I_CALIBRATED = range(40, 44)
I_ST_INIT, I_ST_ACTIVE, I_ST_DEGRADED, I_ST_SAFE, I_ST_FAULT, I_OFF = range(44, 50)   # state codes, OFF's rung
I_F = 50                  # fault bits, by the K_* below
K_INPUT_RANGE, K_CRC, K_COUNTER, K_FOREIGN, K_OVERRUN, K_ESTIMATOR, K_ACTUATOR, K_TORQUE, K_CALIBRATION, \
    K_CAN_BUS_OFF, K_CAN_PASSIVE, K_LATE, K_LATCHED, K_DEGRADE, K_MODE_REJECTED = range(15)
I_ACT_FATAL, I_ACT_DEGRADE = 66, 67      # Actuator_Health bits: the corner is lost; derating, timeout
I_NEEDS = 70              # [N_RUNGS] the causes each rung needs
I_RUNG_CAL = 75           # [N_RUNGS] the rung needs a calibration
I_TIMING_SAFE = 80        # [N_RUNGS] the rung copes with late commands (what a latched LATE_COMMAND leaves)
I_LADDER = 85             # [N_RUNGS x N_RUNGS] each requested mode's rungs, best first, -1 after the last
# the health report's plan (palsctl.safety writes it, [I_PLAN:I_PLAN_END], for the report's message names)
I_PLAN = 110
I_WATCH_ROW = 110         # [N_WATCHED] each watched message's row in the report (-1: missing from it)
I_WATCH_FAULT = 118       # [N_WATCHED] its fault bit
I_MISSING_FAULTS = 126    # the fault bits of the watched messages missing from the report (deny by default)
I_MISSING_LOST = 127      # their cause bits
I_INPUT_ROW = 128         # [N_INPUTS] each input's message row in the report (-1: not in it, not checked)
I_PLAN_END = I_INPUT_ROW + N_INPUTS
# what the cycle keeps of the report
I_FRESH = 150             # a new plan: look at every watched message's range errors on the next cycle
I_LAST_RANGE = 151        # [N_WATCHED] each watched message's range errors at the last look
I_RANGE_TOTAL = 159       # the report's range errors at the last look
I_LAST_FAULTS = 160       # the last cycle's fault bits (a Decision changed: EV_OUTPUT)
N_SI = 161
# the supervisor's float64 array ``sf``
F_SCALE, F_FOREIGN_T, F_RAMP, F_DEADLINE, F_LATCH_WINDOW = range(5)
F_LATCH_T = 8             # [N_CAUSES] when each cause latched
F_TRIP_T = 20             # [N_CAUSES x TIMES] its recent trip times
N_SF = F_TRIP_T + N_CAUSES * TIMES

# --- the corner monitor's int64 array ``ci`` ----------------------------------------------------------
C_LOST, C_DERATED, C_KEPT, C_SILENT, C_BY_REPORT, C_NCMD, C_CMD_AT, C_HAVE_MEAS = range(8)
C_EVENTS = 8              # corners with an event this cycle
C_EV = 10                 # [4] the event: EV_* below
C_FROZEN = 14             # [4] frames in a row with the value unchanged
C_FAULTS = 18             # [4] this cycle's Actuator_Health bits
C_LOSSES = 22             # [4] recent losses by report (their times: G_LOSS_T)
C_REARM_LOSSES = 26       # parameters: losses by report within the window that keep a corner lost,
C_FATAL, C_TIMED_OUT, C_DERATING = 27, 28, 29    # Actuator_Health bits: lost; timed out; derating
C_SHORTFALL = 30          # [4] work: the measurement is a derated corner's shortfall
N_CI = 34
# corner events
CE_REPORTED, CE_KEPT, CE_BACK, CE_SILENT, CE_DERATED, CE_DISAGREE = range(1, 7)
# the corner monitor's float64 array ``cf``
G_SINCE = 0               # [4] disagreement start [s] (NaN: none)
G_EXCESS = 4              # [4] its excess beyond DISAGREE_NM, integrated [N m s]
G_SHORT = 8               # [4] the most a short corner gave meanwhile [N m]
G_DERATED = 12            # [4] a derated corner's limit [N m]
G_CLEAR_T = 16            # [4] time its report went clear [s] (NaN: not yet)
G_MEAS = 20               # [4] this cycle's measured torques [N m]
G_LAST_MEAS = 24          # [4] the last judged frame's
G_EV_LO, G_EV_HI, G_EV_FOR, G_EV_EXCESS = 28, 32, 36, 40    # [4] each the event's commands' range, time, excess
G_LAST_T = 44             # time of the last judged Actuator_Status [s] (NaN: none)
G_REARM_WINDOW = 45       # [s] parameter
G_FULL_SCALE = 46         # [N m] parameter: a reading pinned here is saturated, not frozen
G_OUTSIDE = 48            # [4] work: how far the measurement lies outside the command envelope [N m]
G_CMD = 52                # [ENVELOPE_FRAMES x 4] the last gated commands, a ring
G_LOSS_T = G_CMD + 4 * ENVELOPE_FRAMES     # [4 x TIMES] recent loss times
N_CF = G_LOSS_T + 4 * TIMES

# --- what a cycle changed (supervise's return value >> 32; the low 32 bits are the faults) -------------------
EV_FOREIGN = 1            # a foreign sender appeared
EV_CORNER = 2             # a corner event (ci[C_EVENTS])
EV_LATCH = 4              # causes latched (si[I_NEW_LATCHED])
EV_RUNG = 8               # a rung change with an event (from I_PREV_RUNG)
EV_STATE = 16             # a state change (from I_PREV_STATE)
EV_CHANGED = 32           # the state or the rung changed
EV_OUTPUT = 64            # the fault bits or the scale differ from the last cycle's (``cycle`` only)
EV_EVENTS = EV_FOREIGN | EV_CORNER | EV_LATCH | EV_RUNG | EV_STATE | EV_CHANGED    # Python has work to do
# supervise's ``flags``
IN_VALID, IN_ESTIMATOR_OK, IN_TORQUE_VALID, IN_FAULTS, IN_MEASURED, IN_MEASURED_NEW, IN_CAN_PASSIVE, \
    IN_CAN_BUS_OFF, IN_REJECTED = 1, 2, 4, 8, 16, 32, 64, 128, 256     # IN_REJECTED: a mode request was refused
