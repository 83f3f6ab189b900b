"""Array layout of the plant and the env: the one place that knows positions in their arrays.

The kernel works on four flat float64 arrays (Brax/gymnax style, no Python objects in the hot loop):

* ``x``  continuous state, ``N_STATE`` entries: per lane ``N_LANE_STATE`` entries starting at
  ``lane * N_LANE_STATE``, then the surface.
* ``d``  discrete (sampled / hysteresis) memory, ``N_DISC`` entries.
* ``lp`` lane parameters, shape ``(2, N_LANE_PARAM)``.
* ``gp`` global parameters, ``N_GLOBAL_PARAM`` entries.

and records what it did into rows of ``N_SIG`` signals (``SIG_*``). Around it the env
(hydro_env.env_core) keeps, per plant, the sensor noise (``NZ_*``), the observed features of each
computer frame (``F_*``, named by ``FEATURES``, scaled by ``FEATURE_SCALE``), the reward terms
(``R_*``) and the info table (``I_*``, the columns of ``INFO_KEYS``). A "per lane" entry holds lane 1
at the index and lane 2 at the index + 1.

numba treats these module-level integers as compile-time constants.
"""

# ---------------------------------------------------------------- continuous state, per lane
S_SUPPLY_P = 0  # supply pressure after line loss and fluid inertia, psi (3.1)
S_INLET_P = 1  # inlet line pressure between check valve and EHSV (Ps_CV), psi (eq 3.11)
S_RETURN_P = 2  # return line pressure between EHSV and return check valve, psi (eq 3.12)
S_ARM_ANGLE = 3  # torque-motor armature / flapper angle theta, rad (eq 3.13)
S_ARM_RATE = 4  # armature angular rate, rad/s
S_SPOOL_X = 5  # spool position xv, in (eq 3.15)
S_SPOOL_V = 6  # spool velocity, in/s
S_SPOOL_A = 7  # spool acceleration, in/s^2 (third state of the pilot-stage transfer function)
S_P1 = 8  # extension chamber pressure, psi (eq 3.24)
S_P2 = 9  # retraction chamber pressure, psi (eq 3.25)
S_XP = 10  # piston position, in (eq 3.27)
S_VP = 11  # piston velocity, in/s
S_CURRENT = 12  # servo-amplifier output current into the EHSV, mA (3.2.1.4)
S_LVDT = 13  # LVDT filtered position (before tolerance gain and bias), in (3.2.1.1)
N_LANE_STATE = 14
S_THETA = 2 * N_LANE_STATE  # surface angle, rad, actuator convention (+ = trailing edge up) (eq 3.36)
S_OMEGA = S_THETA + 1  # surface angular rate, rad/s
N_STATE = S_OMEGA + 1

LANE_STATE_NAMES = (
    "supply_pressure_psi",
    "inlet_line_pressure_psi",
    "return_line_pressure_psi",
    "armature_angle_rad",
    "armature_rate_rad_s",
    "spool_position_in",
    "spool_velocity_in_s",
    "spool_acceleration_in_s2",
    "chamber1_pressure_psi",
    "chamber2_pressure_psi",
    "ram_position_in",
    "ram_velocity_in_s",
    "servo_current_ma",
    "lvdt_filtered_in",
)
STATE_NAMES = tuple(
    f"{n}[lane{lane + 1}]" for lane in range(2) for n in LANE_STATE_NAMES
) + ("surface_angle_rad", "surface_rate_rad_s")
assert len(STATE_NAMES) == N_STATE

# ---------------------------------------------------------------- discrete memory
D_RATE_LIMITED_CMD = 0  # rate-limited command, deg (3.2.1.3.1)
D_FRAME = 1  # frames (2 ms computer cycles) run so far, stored as float
D_LANE0 = 2
DL_INTEGRAL = 0  # PID integral path, mA (3.2.1.3.3)
DL_PREV_ERROR = 1  # PID previous error, in
DL_DAC_CURRENT = 2  # current command held by the DAC, mA (3.2.1.4)
DL_LVDT_SAMPLE = 3  # ADC sample of the LVDT, in (3.2.1.2)
DL_BACKLASH_OUT = 4  # backlash (play operator) output angle, rad (3.2.3)
DL_XP_CMD = 5  # ram position command, in (3.2.1.3.2)
# this run's failure on the lane (failures.py); set by the scenario, constant during a run
DL_FAIL_TYPE = 6  # failures.NONE, ELECTRICAL_SOLID, ...
DL_FAIL_ONSET = 7  # s
DL_FAIL_FREQ = 8  # Hz
DL_FAIL_AMP = 9  # mA (electrical) or in (LVDT)
DL_FAIL_WAVE = 10  # failures.SQUARE, SINE, TRIANGLE
DL_FAIL_PHASE = 11  # rad
DL_PASSIVATED_AT = 12  # s, time of the (latched) passivation command; -1 while active
# real kinematics (eq 3.37-3.38) of this frame: quadratics in (xp - DL_KIN_XC) refitted at the start of
# every computer frame from the exact law of cosines (surface.refit_kinematics)
DL_KIN_XC = 13  # in, ram position the quadratics are centred on
DL_KIN_ANGLE = 14  # 3 coefficients: theta_p (rad)
DL_KIN_INV_ARM = 17  # 3 coefficients: 1/arm (1/in)
DL_KIN_STIFFNESS = 20  # 3 coefficients: lug + actuator chain stiffness (lbf.in/rad)
N_LANE_DISC = 23
N_DISC = D_LANE0 + 2 * N_LANE_DISC

# ---------------------------------------------------------------- lane parameters
LP_SUPPLY_PRESSURE = 0  # psi
LP_SUPPLY_LOSS_GAIN = 1  # psi.s/in3
LP_LVDT_GAIN = 2  # -
LP_LVDT_BIAS = 3  # in
LP_SERVO_AMP_GAIN = 4  # -
LP_NEUTRAL_LENGTH = 5  # in
LP_HINGE_DISTANCE = 6  # in
LP_HORN_RADIUS = 7  # in
LP_NEUTRAL_ANGLE = 8  # rad (derived, eq 3.38 at L0)
LP_FEEDBACK_SPRING = 9  # lbf/in
LP_PISTON_AREA = 10  # in2
LP_V01 = 11  # in3
LP_V02 = 12  # in3
LP_FRICTION = 13  # lbf
LP_ACTUATOR_STIFFNESS = 14  # lbf/in
LP_PISTON_MASS = 15  # lbf.s2/in
LP_PISTON_DAMPING = 16  # lbf.s/in
LP_BACKLASH_HALF = 17  # rad (half width of the play)
LP_LUG_STIFFNESS = 18  # lbf.in/rad
LP_INV_PISTON_MASS = 19  # in/(lbf.s2), derived
N_LANE_PARAM = 20

# ---------------------------------------------------------------- global parameters
GP_DT = 0  # integrator sub-step, s
GP_SUBSTEPS = 1  # sub-steps per computer frame (stored as float)
GP_FRAME_PERIOD = 2  # T_ES, s
GP_FLUID_TAU = 3  # fluid-inertia time constant, s
GP_SYSTEM_RETURN_P = 4  # psi
GP_LVDT_WC = 5  # rad/s
GP_RATE_LIMIT = 6  # deg/s
GP_CMD_MAX = 7  # deg
GP_CMD_MIN = 8  # deg
GP_KP = 9
GP_KI = 10
GP_KD = 11
GP_INT_LIMIT = 12  # mA
GP_CURRENT_LIMIT = 13  # mA
GP_PID_FORM = 14  # 0: per-sample Ki, Kd; 1: Simulink form Ki*Ts, Kd/Ts
GP_PID_OUTPUT_GAIN = 15  # named calibration factor on the PID output (docs/validation.md)
GP_SA_WC = 16  # rad/s
GP_L0_NOM = 17
GP_C_NOM = 18
GP_R_NOM = 19
GP_THETA0_NOM = 20
GP_CV_AREA = 21  # in2
GP_INLET_CRACK = 22  # psi
GP_INLET_VOLUME = 23  # in3
GP_RETURN_CRACK = 24  # psi
GP_RETURN_VOLUME = 25  # in3
GP_CV_CD_MAX = 26
GP_CV_FULL_OPEN_RATIO = 27
GP_KT = 28  # in.lbf/mA
GP_JA = 29  # in.lbf.s2
GP_FLAPPER_R = 30  # in
GP_SPOOL_B = 31  # in
GP_KQP_AV = 32  # 1/s  (Kqp / Av)
GP_WHP = 33  # rad/s
GP_ZHP = 34  # -
GP_SLOT_LENGTH = 35  # in
GP_SLOT_WIDTH = 36  # in
GP_OVERLAP = 37  # in
GP_ALEAK1 = 38  # in2 (ALEAK1..ALEAK5 consecutive)
GP_ALEAK5 = 42
GP_CD = 43
GP_SQRT_2_RHO = 44  # sqrt(2/rho), (in3/s)/(in2*sqrt(psi))
GP_P_TRANSITION = 45  # orifice regularisation pressure, psi
GP_AEXT = 46
GP_AINT = 47
GP_ANTICAV_CRACK = 48
GP_XP_MAX = 49
GP_XP_MIN = 50
GP_STOP_STIFFNESS = 51
GP_STOP_DAMPING = 52
GP_FRICTION_VELOCITY = 53  # in/s
GP_BULK_MODULUS = 54
GP_SURF_STIFFNESS = 55
GP_SURF_DAMPING = 56
GP_SURF_INERTIA = 57
GP_CAVITATION_P = 58  # psi, pressure floor of the chambers and lines
GP_INTEGRATOR = 59  # 0: semi-implicit (symplectic) Euler, 1: Heun (RK2), 2: classic RK4
GP_KIN_X0 = 60  # start of the kinematics table grid, in
GP_KIN_INV_H = 61  # 1 / grid spacing, 1/in
# derived reciprocals (multiplications instead of divisions in the hot loop)
GP_INV_JA = 62
GP_INV_SURF_INERTIA = 63
GP_INV_FLUID_TAU = 64
GP_INLET_INV_RAMP = 65  # 1/psi, check valves: 1 / ((ratio - 1) * P_crack)
GP_RETURN_INV_RAMP = 66
GP_ANTICAV_INV_RAMP = 67
GP_BETA_OVER_V_INLET = 68  # psi/in3
GP_BETA_OVER_V_RETURN = 69
GP_MSV_SWITCH_TIME = 70  # s, mode-select valve active -> damped
GP_DAMPING_ORIFICE = 71  # in2, mode-select valve damping orifice (damped mode)
GP_FLAPPER_STOP = 72  # rad, armature angle at which the flapper touches a nozzle
GP_SPOOL_STOP = 73  # in, spool travel to its end caps
GP_FATIGUE_DECIMATION = 74  # sub-steps between two samples of the loads fed to the rainflow counters
GP_VALID_P_MIN = 75  # psi: a pressure below this means the integration diverged
GP_VALID_P_MAX = 76  # psi: ... above this
GP_INV_P_TRANSITION = 77  # 1/psi, derived: the kernel multiplies instead of dividing (no divider in the hot loop)
GP_SQRT_P_TRANSITION = 78  # sqrt(psi), derived
GP_INV_FRICTION_VELOCITY = 79  # s/in, derived
N_GLOBAL_PARAM = 80

INTEGRATORS = ("symplectic_euler", "heun", "rk4")

# ---------------------------------------------------------------- auxiliary outputs of one derivative call
A_LOAD = 0  # per lane: reaction load Fr on the piston, lbf (eq 3.39 Fr1, Fr2); lane k at A_LOAD + k
A_SUPPLY_FLOW = 2  # per lane: flow through the inlet check valve Qs, in3/s
A_RETURN_FLOW = 4  # per lane: flow through the return check valve Qt, in3/s
A_RAM_ANGLE = 6  # per lane: actuator angle theta_p from real kinematics, rad (eq 3.38)
A_SPAR_ANGLE = 8  # theta_s, rad (eq 3.32)
A_ANTICAV_FLOW = 9  # per lane: Qac1 + Qac2, in3/s
A_EXT_LEAK_FLOW = 11  # per lane: Qep1 + Qep2 to ambient, in3/s
A_COIL_CURRENT = 13  # per lane: current in the EHSV coil after failures / passivation, mA
N_AUX = 15

# ---------------------------------------------------------------- fatigue counters (fatigue.py)
# rows of the (N_FATIGUE, k) rainflow state array: lane 1 rod, lane 1 lug, lane 2 rod, lane 2 lug
FAT_ROD = 0
FAT_LUG = 1
N_FATIGUE = 4

# ---------------------------------------------------------------- recorded signals (kernel.record)
# one row of the (frames, N_SIG) table every kernel entry point records: one row per computer frame
SIG_TIME = 0
SIG_SURFACE_DEG = 1  # aircraft convention (+ = trailing edge down), deg
SIG_COMMAND_DEG = 2  # rate-limited, clamped command, deg
SIG_RAM = 3  # per lane
SIG_RAM_CMD = 5  # per lane (same for both lanes in the healthy computer)
SIG_LVDT = 7  # per lane, ADC sample
SIG_P1 = 9
SIG_P2 = 11
SIG_SPOOL = 13
SIG_CURRENT = 15  # servo current into the EHSV, mA
SIG_DAC = 17  # PID current command held by the DAC, mA
SIG_LOAD = 19  # reaction load Fr, lbf
SIG_FORCE_FIGHT = 21
SIG_SUPPLY_FLOW = 22
SIG_INLET_P = 24
SIG_RETURN_P = 26
SIG_SUPPLY_P = 28
SIG_SPAR_DEG = 30
SIG_COIL_CURRENT = 31  # per lane: current in the EHSV coil after failures / passivation, mA
SIG_MODE = 33  # per lane: mode-select valve position, 0 active .. 1 damped
SIG_LVDT_SENSOR = 35  # per lane: what a healthy LVDT reads now (Tol * filtered position + bias), in
N_SIG = 37

# ---------------------------------------------------------------- sensor noise of one plant (observe.py)
# the scenario's SensorNoise as one row of the batch's (n, N_NOISE) array
NZ_LVDT_STD = 0  # in
NZ_LVDT_QUANTUM = 1  # in
NZ_PRESSURE_STD = 2  # psi
NZ_PRESSURE_QUANTUM = 3  # psi
NZ_CURRENT_STD = 4  # mA
N_NOISE = 5

# ---------------------------------------------------------------- observation features (observe.py)
# columns of one observed computer frame; an observation is window_frames of these rows, oldest
# first, each feature divided by its fixed physical range FEATURE_SCALE (to ~[-1, 1])
F_LVDT = 0  # per lane: LVDT ram position as the ADC samples it, in
F_DELTA_P = 2  # per lane: chamber pressure difference P1 - P2 (each sensed), psi
F_CURRENT_CMD = 4  # per lane: servo current the computer commands, mA
F_SURFACE_CMD = 6  # surface command after the rate limiter, deg
F_MODE = 7  # per lane: 1 once passivated
N_FEATURES = 9
FEATURES = ("lvdt_in_1", "lvdt_in_2", "delta_p_psi_1", "delta_p_psi_2", "current_cmd_ma_1", "current_cmd_ma_2",
            "surface_cmd_deg", "mode_1", "mode_2")
FEATURE_SCALE = (2.0, 2.0, 3000.0, 3000.0, 8.0, 8.0, 25.0, 1.0, 1.0)  # in, in, psi, psi, mA, mA, deg, -, -
assert len(FEATURES) == len(FEATURE_SCALE) == N_FEATURES
assert [FEATURES.index(f"{n}_{lane + 1}") for lane in range(2) for n in ("lvdt_in", "delta_p_psi", "current_cmd_ma",
                                                                         "mode")] \
    == [c + lane for lane in range(2) for c in (F_LVDT, F_DELTA_P, F_CURRENT_CMD, F_MODE)]
assert FEATURES[F_SURFACE_CMD] == "surface_cmd_deg"

# ---------------------------------------------------------------- one env step: reward terms, info table (env_core.py)
# columns of the batch's (n, N_REWARD_TERMS) reward terms, in units of the exposure budget
R_DAMAGE = 0  # fatigue damage spent in the step
R_FALSE_PASSIVATION = 1  # a healthy lane passivated
R_STRUCTURE = 2  # the budget spent
R_SURFACE_LOST = 3  # both lanes passivated
N_REWARD_TERMS = 4
REWARD_TERMS = ("damage", "false_passivation", "structure", "surface_lost")
# the four rupture points, in fatigue-counter order: row 2 * lane + FAT_ROD / FAT_LUG of the counters
DAMAGE_POINTS = ("rod_1", "lug_1", "rod_2", "lug_2")
assert len(REWARD_TERMS) == N_REWARD_TERMS and len(DAMAGE_POINTS) == N_FATIGUE
assert [DAMAGE_POINTS.index(f"{p}_{lane + 1}") for lane in range(2) for p in ("rod", "lug")] \
    == [2 * lane + r for lane in range(2) for r in (FAT_ROD, FAT_LUG)]

# columns of the info table (env_core._fill_info, one row per plant): INFO_KEYS in order; the seed,
# an int64 not exact in float64, is the last key and not in the table (N_INFO columns)
I_TIME = 0  # s
I_BUDGET = 1
I_BUDGET_USED = 2
I_DAMAGE_RATE = 3  # 1/s
I_DAMAGE = 4  # per rupture point, DAMAGE_POINTS order
I_REWARD = I_DAMAGE + N_FATIGUE  # per reward term, REWARD_TERMS order
I_PASSIVATED = I_REWARD + N_REWARD_TERMS  # per lane
I_DETECTION_TIME = I_PASSIVATED + 2
I_CORRECT_ISOLATION = I_DETECTION_TIME + 1
I_OMF_PRESENT = I_CORRECT_ISOLATION + 1
I_OMF_ACTIVE = I_OMF_PRESENT + 1
I_OMF_LANE = I_OMF_ACTIVE + 1
I_OMF_KIND = I_OMF_LANE + 1
I_OMF_ONSET = I_OMF_KIND + 1
I_OMF_FREQUENCY = I_OMF_ONSET + 1
I_OMF_AMPLITUDE = I_OMF_FREQUENCY + 1
I_DAMAGING = I_OMF_AMPLITUDE + 1
I_DIVERGED = I_DAMAGING + 1
I_DIVERGED_STATE = I_DIVERGED + 1
N_INFO = I_DIVERGED_STATE + 1
# (key, Python type) of the info of every step, the table's columns then the seed (env.py's "Info" table)
INFO_KEYS = (("time_s", float), ("budget", float), ("budget_used", float), ("damage_rate_per_s", float)) \
    + tuple((f"damage_{p}", float) for p in DAMAGE_POINTS) \
    + tuple((f"reward_{t}", float) for t in REWARD_TERMS) \
    + (("passivated_1", bool), ("passivated_2", bool), ("detection_time_s", float), ("correct_isolation", bool),
       ("omf_present", bool), ("omf_active", bool), ("omf_lane", int), ("omf_kind", int), ("omf_onset_s", float),
       ("omf_frequency_hz", float), ("omf_amplitude", float), ("damaging", int), ("diverged", bool),
       ("diverged_state", int), ("scenario_seed", int))
assert len(INFO_KEYS) == N_INFO + 1 and INFO_KEYS[-1][0] == "scenario_seed"
assert [INFO_KEYS[j][0] for j in (I_TIME, I_BUDGET, I_BUDGET_USED, I_DAMAGE_RATE, I_DAMAGE, I_REWARD, I_PASSIVATED,
                                  I_DETECTION_TIME, I_CORRECT_ISOLATION, I_OMF_PRESENT, I_OMF_ACTIVE, I_OMF_LANE,
                                  I_OMF_KIND, I_OMF_ONSET, I_OMF_FREQUENCY, I_OMF_AMPLITUDE, I_DAMAGING, I_DIVERGED,
                                  I_DIVERGED_STATE)] \
    == ["time_s", "budget", "budget_used", "damage_rate_per_s", "damage_rod_1", "reward_damage", "passivated_1",
        "detection_time_s", "correct_isolation", "omf_present", "omf_active", "omf_lane", "omf_kind", "omf_onset_s",
        "omf_frequency_hz", "omf_amplitude", "damaging", "diverged", "diverged_state"]
