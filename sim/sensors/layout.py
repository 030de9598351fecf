"""Slots of the flat sample vectors each sensor returns (one float64 array per sample).

A flat array per sample keeps the compiled paths cheap and gives the fault table
(`sim.sensors.faults`) one place to act: it edits the value slots of a sample.
"""

# IMU: the average body rate and specific force over the sample interval (PX4's
# delta angle / delta velocity divided by dt), FRD, SI.
I_T, I_DT = 0, 1           # time at the end of the interval, s; interval, s
I_GYRO = 2                 # 2..4 rad/s
I_ACC = 5                  # 5..7 m/s^2 (specific force: reads -g along body z at rest, level)
I_CLIP = 8                 # bit i set: accel axis i clipped at its range
N_IMU = 9
IMU_VALUES = (I_GYRO, I_ACC + 3)

B_T, B_PRESS, B_TEMP, B_ALT = 0, 1, 2, 3   # s, Pa, deg C, m AMSL (ISA altitude of the pressure)
N_BARO = 4
BARO_VALUES = (B_PRESS, B_ALT + 1)

# GNSS: a fix is valid at G_T (its time of validity) and reaches the autopilot at G_TARR.
G_T, G_TARR = 0, 1
G_LAT, G_LON, G_ALT = 2, 3, 4      # deg, deg, m AMSL
G_VEL = 5                          # 5..7 NED m/s
G_FIX, G_SATS, G_HDOP, G_VDOP = 8, 9, 10, 11
G_EPH, G_EPV, G_SACC = 12, 13, 14  # the receiver's reported 1-sigma accuracies, m, m, m/s
G_NED = 15                         # 15..17 the same fix as NED metres from home (for tests and logs)
N_GNSS = 18
GNSS_VALUES = (G_LAT, G_VEL + 3)

M_T, M_FIELD = 0, 1                # s; 1..3 body-frame field, gauss
N_MAG = 4
MAG_VALUES = (M_FIELD, M_FIELD + 3)

R_T, R_DIST, R_VALID = 0, 1, 2     # s, m along body z, 1.0 when within range
N_RNG = 3
RNG_VALUES = (R_DIST, R_DIST + 1)
