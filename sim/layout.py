"""Index layout of the flat state and parameter vectors.

The plant's hot path is compiled with numba, which is fastest on flat float64
arrays; these constants give every slot a name so no other module hard-codes a
number. Frames: NED world, FRD body, SI units, Hamilton quaternion [w, x, y, z]
that rotates body vectors into the world frame.
"""

# ---- state vector ---------------------------------------------------------
S_POS = 0        # 0..2   position NED, m
S_VEL = 3        # 3..5   velocity NED, m/s
S_QUAT = 6       # 6..9   attitude quaternion body->world [w, x, y, z]
S_RATE = 10      # 10..12 body rates FRD (p, q, r), rad/s
S_ROTOR = 13     # 13..16 rotor speeds w1..w4, rad/s
S_ENERGY = 17    # battery energy left, J
S_LOAD_R = 18    # 18..20 load position relative to the vehicle CoM, NED, m
S_LOAD_V = 21    # 21..23 load velocity relative to the vehicle, NED, m/s
N_INTEGRATED = 24  # slots 0..23 are integrated by RK4
S_TIME = 24      # simulated time, s
S_LANDED = 25    # 1.0 when resting on the ground
S_TOUCHDOWN_V = 26  # downward speed at the last touchdown, m/s (NaN before any)
S_CRASHED = 27   # 1.0 once a touchdown exceeded the vehicle's crash speed
S_EMPTY = 28     # 1.0 once the battery is empty (no thrust from then on)
S_HOP = 29       # greatest height above the ground since the last lift-off, m
S_POWER = 30     # battery power at this state (OCV * I, what the pack loses), W (algebraic, set each step)
S_VOLT = 31      # battery terminal voltage at this state, V (algebraic, set each step)
S_LOAD_REST = 32  # 1.0 while the slung load rests on the ground
N_STATE = 33

# ---- input modes ----------------------------------------------------------
MODE_MOTOR = 0   # u = commanded rotor speeds w1..w4, rad/s
MODE_WRENCH = 1  # u = ideal body wrench [T (N, along -z body), tau1, tau2, tau3 (N m)]

# ---- step status codes ----------------------------------------------------
OK = 0
ERR_INPUT = 1    # a non-finite input
ERR_STATE = 2    # the state became non-finite

# ---- parameter vector -----------------------------------------------------
P_MASS = 0       # vehicle mass m_Q, kg
P_G = 1          # gravity, m/s^2
P_RHO = 2        # air density, kg/m^3
P_J = 3          # 3..11  inertia matrix, row-major, kg m^2
P_JINV = 12      # 12..20 its inverse
P_KT = 21        # thrust coefficient k_T, N/(rad/s)^2
P_KD = 22        # reaction-torque coefficient k_drag, N m/(rad/s)^2
P_TAU = 23       # motor time constant, s (0 = ideal motors)
P_WMIN = 24      # rad/s
P_WMAX = 25      # rad/s
P_CP = 26        # rotor power coefficient CP = k_T^1.5 / sqrt(2 rho A), W/(rad/s)^3
P_RX = 27        # 27..30 rotor x positions (FRD), m
P_RY = 31        # 31..34 rotor y positions (FRD), m
P_SPIN = 35      # 35..38 +1: reaction torque on the airframe about +z body (prop turns CCW seen from above)
P_HAS_BATT = 39  # 1.0 when the vehicle has a battery
P_ECAP = 40      # battery energy when full, J (seed 001: V_nominal * Q * 3600)
P_RINT = 41      # pack internal resistance, ohm
P_NCELL = 42     # cells in series
P_OCV = 43       # 43..53 open-circuit voltage per cell at SoC 0.0, 0.1, ... 1.0, V
N_OCV = 11
P_DRAG = 54      # linear body drag, N/(m/s) of air-relative velocity
P_WIND = 55      # 55..57 constant wind NED, m/s
P_GUST = 58      # 58..93 gusts: axis-major, N_GUST components of (amplitude, omega, phase)
N_GUST = 4
P_LOAD_M = 94    # slung load mass m_P, kg (0 = no load)
P_LOAD_L = 95    # cable length L, m
P_HOLD = 96      # 1.0: the vehicle's translation is held fixed (a test stand)
P_GROUND = 97    # 1.0: a flat ground plane at z = 0
P_CRASH_V = 98   # touchdown speed above which the landing is a crash, m/s
P_AINV = 99      # 99..114 inverse allocation matrix (row-major 4x4), for wrench-mode bookkeeping
P_FM = 115       # rotor figure of merit; 0 = seed 001's ideal model (P = CP w^3, torque k_drag w^2)
P_INV2RA = 116   # 1 / (2 rho A_disk), (m/s)^2 per N: momentum theory's hover induced velocity^2 per thrust
P_KV = 117       # motor top speed per terminal volt under load, rad/s/V (0 = no voltage limit)
P_RDRAG = 118    # rotor drag, N per (rad/s * m/s) of in-plane air velocity, per rotor
P_JROT = 119     # rotor + bell inertia about the shaft, kg m^2 (reaction torque J_r w')
P_TAU_DN = 120   # motor time constant when slowing down, s
P_LOAD_MU = 121  # friction coefficient of the load on the ground
P_WIND_T = 122   # memo, not a parameter: the time of the wind last evaluated (NaN: none yet; core.wind_now)
P_WIND_NOW = 123  # 123..125 memo: that wind, NED, m/s
N_PARAM = 126
