"""vfc.estimator: an error-state EKF in EKF2's form, fed by the simulated sensors (no I/O).

`vfc.estimator.ekf.Ekf` is the filter, `vfc.estimator.onboard.Sensing` the vehicle-side glue,
`vfc.estimator.params.EkfParams` its EKF2-named parameters (importing this package stays cheap:
the parameter table reads those defaults).
"""

from .params import PROFILE_TUNING, EkfParams

__all__ = ["EkfParams", "PROFILE_TUNING"]
