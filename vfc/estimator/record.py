"""What the vehicle's log and the trace keep of sensing: each sensor's newest raw sample, the estimate with
its 1-sigma bounds, and each innovation the filter recorded, to be set beside the true state.

A SensingRecord looks at a Sensing (vfc.estimator.onboard) at the log's or the trace's rate and returns
only what is new since its last look, each at its own time: a sample at the time it was taken, a GNSS fix
at its time of validity, an innovation at the fusion horizon's time (the measurement's). Between two looks a
sensor faster than the look keeps only its newest sample, and a kind of innovation only its newest (what
EkfStatus.innovations holds): at 50 Hz that is every GNSS fix, barometer, compass and range fusion.
"""

from __future__ import annotations

import math

from sim.frames import euler_from_quat
from sim.sensors.layout import (
    B_ALT, B_PRESS, B_T, B_TEMP, G_EPH, G_EPV, G_FIX, G_HDOP, G_LAT, G_LON, G_ALT, G_NED, G_SACC, G_SATS, G_T,
    G_TARR, G_VDOP, G_VEL, I_ACC, I_CLIP, I_GYRO, I_T, M_FIELD, M_T,
)

from .core import E_BA, E_BG, E_P, E_TH, E_V, X_BA, X_BG, X_P, X_Q, X_V
from .ekf import GNSS_NAMES, SCALAR_NAME

# the innovation kinds a log or a trace carries (EkfStatus.innovations' keys), in column order
INNOVATION_KINDS = GNSS_NAMES + tuple(SCALAR_NAME.values())

# the trace's extra columns with `vfc fly --trace` on sensors (Trace.keep_sensing): the newest raw samples,
# NaN until a sensor's first; then each innovation kind's innovation, its 1-sigma and its test ratio, NaN
# in the rows where the filter fused none of that kind since the row before
SAMPLE_COLUMNS = ("imu_ax", "imu_ay", "imu_az", "imu_gx", "imu_gy", "imu_gz", "baro_alt", "mag_x", "mag_y",
                  "mag_z", "rng_dist", "gnss_n", "gnss_e", "gnss_d", "gnss_vn", "gnss_ve", "gnss_vd", "gnss_fix",
                  "gnss_sats", "gnss_eph", "gnss_epv")
INNOVATION_COLUMNS = tuple(f"{p}_{k}" for k in INNOVATION_KINDS for p in ("innov", "innov_sd", "ratio"))
SENSING_COLUMNS = SAMPLE_COLUMNS + INNOVATION_COLUMNS

NAN = math.nan


class SensingRecord:
    def __init__(self, sensing):
        self.s = sensing
        self._samples: dict[str, float] = {}  # sensor -> time of the last sample returned
        self._innovations: dict[str, float] = {}  # innovation kind -> horizon time of the last one returned

    @staticmethod
    def _new(seen: dict[str, float], key: str, t: float) -> bool:
        if seen.get(key) == t:
            return False
        seen[key] = t
        return True

    def estimate(self) -> dict:
        """The output estimate (NED m, m/s, rad), its 1-sigma per axis from the covariance (the attitude's
        as the error rotation about north, east and down, rad; NaN until the tilt is aligned), the IMU
        biases, and ESTIMATOR_STATUS's flags, test ratios and accuracies."""
        e = self.s.ekf
        o, x = e.out.tolist(), e.X.tolist()
        roll, pitch, yaw = euler_from_quat(o[X_Q:X_Q + 4])
        d = e.P.diagonal().tolist() if e.status.tilt_aligned else [NAN] * (E_BA + 3)
        sd = [math.sqrt(v) for v in d]
        st = self.s.estimator_status()
        return {"x": o[X_P], "y": o[X_P + 1], "z": o[X_P + 2], "vx": o[X_V], "vy": o[X_V + 1], "vz": o[X_V + 2],
                "roll": roll, "pitch": pitch, "yaw": yaw,
                "sd_x": sd[E_P], "sd_y": sd[E_P + 1], "sd_z": sd[E_P + 2],
                "sd_vx": sd[E_V], "sd_vy": sd[E_V + 1], "sd_vz": sd[E_V + 2],
                "sd_att_n": sd[E_TH], "sd_att_e": sd[E_TH + 1], "sd_att_d": sd[E_TH + 2],
                "gyro_bias": x[X_BG:X_BG + 3], "sd_gyro_bias": sd[E_BG:E_BG + 3],
                "accel_bias": x[X_BA:X_BA + 3], "sd_accel_bias": sd[E_BA:E_BA + 3],
                "flags": st[1], "vel_test_ratio": st[2], "pos_horiz_test_ratio": st[3],
                "pos_vert_test_ratio": st[4], "mag_test_ratio": st[5], "hagl_test_ratio": st[6],
                "pos_horiz_accuracy": st[8], "pos_vert_accuracy": st[9]}

    def samples(self) -> list[tuple[str, float, dict]]:
        """The raw samples new since the last look: (sensor, time s, fields), sensor one of imu, baro, mag,
        gnss (time of validity; its NED from home as the receiver reported it) and range (the last valid
        reading, m along the body's z axis)."""
        s, out = self.s, []
        imu = s.last_imu
        if imu is not None and self._new(self._samples, "imu", imu[I_T]):
            out.append(("imu", float(imu[I_T]), {"accel": imu[I_ACC:I_ACC + 3].tolist(),
                                                  "gyro": imu[I_GYRO:I_GYRO + 3].tolist(),
                                                  "clipped": int(imu[I_CLIP])}))
        b = s.last_baro
        if b is not None and self._new(self._samples, "baro", b[B_T]):
            out.append(("baro", float(b[B_T]), {"pressure_pa": float(b[B_PRESS]), "temperature_c": float(b[B_TEMP]),
                                                 "altitude_m": float(b[B_ALT])}))
        m = s.last_mag
        if m is not None and self._new(self._samples, "mag", m[M_T]):
            out.append(("mag", float(m[M_T]), {"field_gauss": m[M_FIELD:M_FIELD + 3].tolist()}))
        f = s.last_fix
        if f is not None and self._new(self._samples, "gnss", f[G_T]):
            out.append(("gnss", float(f[G_T]), {
                "t_arrival_s": float(f[G_TARR]), "lat": float(f[G_LAT]), "lon": float(f[G_LON]),
                "alt": float(f[G_ALT]), "north": float(f[G_NED]), "east": float(f[G_NED + 1]),
                "down": float(f[G_NED + 2]), "vn": float(f[G_VEL]), "ve": float(f[G_VEL + 1]),
                "vd": float(f[G_VEL + 2]), "fix_type": int(f[G_FIX]), "satellites": int(f[G_SATS]),
                "hdop": float(f[G_HDOP]), "vdop": float(f[G_VDOP]), "eph": float(f[G_EPH]), "epv": float(f[G_EPV]),
                "speed_accuracy": float(f[G_SACC])}))
        r = s.ekf.status.last_range
        if r is not None and self._new(self._samples, "range", r[0]):
            out.append(("range", float(r[0]), {"distance_m": float(r[1])}))
        return out

    def innovations(self) -> list[tuple[str, float, float, float, float]]:
        """The innovations recorded since the last look: (kind, horizon time s, innovation, its 1-sigma,
        test ratio), kinds as EkfStatus.innovations names them (gps_vel0..2 and gps_pos0..2 north, east,
        down; baro and range height; heading)."""
        out = []
        for kind, (t, innov, var, ratio) in self.s.ekf.status.innovations.items():
            if self._new(self._innovations, kind, t):
                out.append((kind, float(t), float(innov), math.sqrt(var) if var >= 0 else NAN, float(ratio)))
        return out

    def row(self) -> tuple:
        """One trace row of SENSING_COLUMNS."""
        s = self.s
        imu, b, m, f, r = s.last_imu, s.last_baro, s.last_mag, s.last_fix, s.ekf.status.last_range
        vals = (tuple(imu[I_ACC:I_ACC + 3].tolist() + imu[I_GYRO:I_GYRO + 3].tolist()) if imu is not None
                else (NAN,) * 6)
        vals += (float(b[B_ALT]),) if b is not None else (NAN,)
        vals += tuple(m[M_FIELD:M_FIELD + 3].tolist()) if m is not None else (NAN,) * 3
        vals += (float(r[1]),) if r is not None else (NAN,)
        vals += (tuple(f[G_NED:G_NED + 3].tolist() + f[G_VEL:G_VEL + 3].tolist())
                 + (float(f[G_FIX]), float(f[G_SATS]), float(f[G_EPH]), float(f[G_EPV])) if f is not None
                 else (NAN,) * 10)
        new = {k: v for k, *v in self.innovations()}
        for kind in INNOVATION_KINDS:
            got = new.get(kind)
            vals += (got[1], got[2], got[3]) if got is not None else (NAN, NAN, NAN)
        return vals
