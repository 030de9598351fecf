"""vfc.estimator: an error-state EKF in EKF2's form, fed by the simulated sensors (no I/O)."""

from .ekf import Ekf, EkfStatus
from .params import PROFILE_TUNING, EkfParams

__all__ = ["Ekf", "EkfStatus", "EkfParams", "PROFILE_TUNING"]
