"""Index layout of the packed arrays that the compiled kernels read and write.

The kernels take plain float64 arrays (gymnax-style explicit parameters), so that one can
batch over plants as well as over commands. :mod:`pneuma_gym.plant.pack` builds them from
:class:`~pneuma_gym.params.PlantParams`; nothing else should index them by hand.
"""

# --- per-cylinder parameters, array shape (3, N_CYL_PARAMS) -------------------------
C_AREA_CAP = 0          # A_d, m^2
C_AREA_ROD_SIDE = 1     # A_u, m^2
C_AREA_ROD = 2          # A_r, m^2
C_HALF_STROKE = 3       # m
C_V0_CAP = 4            # dead volume, cap chamber, m^3
C_V0_ROD = 5            # dead volume, rod chamber, m^3
C_MASS = 6              # piston + rod + payload, kg (diagonal of the leg mass matrix)
C_COULOMB = 7           # N
C_STATIC = 8            # N
C_STRIBECK_V = 9        # m/s
C_VISCOUS = 10          # N s/m
C_VALVE_AREA = 11       # effective area of a fully open edge, m^2
C_UNDERLAP = 12         # -
C_NULL_OFFSET = 13      # -
C_SPOOL_OMEGA = 14      # rad/s
C_SPOOL_ZETA = 15       # -
C_WEIGHT = 16           # weight carried by this leg (piston, payload, plate/3), N
C_P_ATM_FORCE = 17      # p_atm A_r, the atmosphere pushing on the rod end, N
# derived, for the integrator's split rule (plant/integrator.py, split_count)
C_INV_MASS = 18         # 1 / C_MASS, 1/kg
C_INV_1P_UNDERLAP = 19  # 1 / (1 + underlap)
C_CHAMBER_FLOW = 20     # R T max(a_in, a_out) g_laminar A_valve, m^3/s: times the open
                        # fraction, over a volume, bounds a chamber's pressure rate (1/s)
N_CYL_PARAMS = 21

# --- global parameters, array shape (N_GLOBAL_PARAMS,) ---------------------------------
G_R = 0
G_K = 1
G_T = 2
G_ALPHA_IN = 3
G_ALPHA_OUT = 4
G_ALPHA_VOL = 5
G_P_ATM = 6
G_P_SUPPLY = 7          # source / regulator set pressure, Pa abs
G_LINE_VOLUME = 8       # m^3; 0 = ideal supply
G_FEED_AREA = 9         # m^2
G_FLOW_MODEL = 10       # 0 = Sanville, 1 = ISO 6358
G_LAMINAR = 11
G_ISO_C_PER_AREA = 12   # sonic conductance per m^2 of effective area, m/(s Pa)
G_ISO_B = 13
G_C1 = 14
G_PCR = 15
G_POS_NOISE = 16        # m
G_POS_RES = 17          # m
G_POS_DECIM = 18        # control ticks between position samples
G_P_NOISE = 19          # Pa
G_P_RES = 20            # Pa
G_INV_SQRT_T = 21       # 1/sqrt(T), K^-1/2
G_SUBSONIC_COEF = 22    # sqrt(2k/(R(k-1)))
G_LAMINAR_SLOPE = 23    # Sanville flow function at laminar_ratio / (1 - laminar_ratio)
G_ISO_LAMINAR_SLOPE = 24  # ISO 6358 phi at laminar_ratio / (1 - laminar_ratio)
G_ISO_INV_1MB = 25      # 1/(1 - b)
G_PSI_CENTRE = 26       # (P_cr + 1)/2: centre of the subsonic polynomial's interval
G_PSI_INV_HALF = 27     # 2/(1 - P_cr)
G_CONDUCTANCE = 28      # laminar mass-flow conductance per m^2 of open edge, kg/(s Pa m^2)
G_LINE_RATE = 29        # bound on the supply line's pressure rate, 1/s (0 without a line)
G_PSI = 30              # PSI_DEGREE + 1 power-series coefficients, see valve.subsonic_psi
PSI_DEGREE = 16
N_GLOBAL_PARAMS = G_PSI + PSI_DEGREE + 1

# --- state, flat array shape (N_STATE,) -------------------------------------------------
# cylinder c occupies [c * N_CYL_STATE, (c + 1) * N_CYL_STATE)
S_X = 0                 # piston position from mid-stroke, m (+ = rod extends, up)
S_V = 1                 # m/s
S_P_CAP = 2             # p_d, lower chamber, Pa abs
S_P_ROD = 3             # p_u, upper chamber, Pa abs
S_SPOOL = 4             # spool position, -1..1
S_SPOOL_RATE = 5        # 1/s
S_MASS_IN_CAP = 6       # integrated net mass flow into the cap chamber, kg (diagnostic)
S_MASS_IN_ROD = 7       # integrated net mass flow into the rod chamber, kg (diagnostic)
N_CYL_STATE = 8
S_P_LINE = 3 * N_CYL_STATE  # supply-line pressure, Pa abs
N_STATE = 3 * N_CYL_STATE + 1

# --- discrete contact mode per cylinder -------------------------------------------------
MODE_SLIDING_UP = 0     # sliding, friction acts downward (the direction is frozen per step)
MODE_STUCK = 1          # held by static friction, v = 0 exactly
MODE_LOWER_STOP = 2     # resting on the retracted end stop
MODE_UPPER_STOP = 3     # resting on the extended end stop
MODE_SLIDING_DOWN = 4   # sliding, friction acts upward

# --- recorded channels, array shape (..., n_records, N_REC) -----------------------------
R_X = 0                 # 3 channels each from here
R_V = 3
R_P_CAP = 6
R_P_ROD = 9
R_SPOOL = 12
R_COMMAND = 15
R_X_MEAS = 18
R_P_MEAS = 21
R_P_LINE = 24           # one channel
N_REC = 25

# --- kernel status codes ---------------------------------------------------------------
#: A pressure above this times the supply pressure counts as a failure. A piston slamming
#: into its end compresses the chamber ahead of it well beyond the supply (10.3 times on a
#: 1.5 m stroke at 15.7 m/s in reliability/fuzz_plants.py); no cylinder survives 100
#: times, and a numerical blow-up turns a pressure negative long before.
P_MAX_FACTOR = 100.0
STATUS_OK = 0
STATUS_NONFINITE = 1    # a state became NaN or infinite
STATUS_PRESSURE = 2     # a pressure left (0, P_MAX_FACTOR p_supply)
STATUS_POSITION = 3     # a piston left its stroke by more than the tolerance
