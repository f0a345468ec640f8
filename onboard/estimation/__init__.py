"""State estimation: a multi-rate EKF (filterpy) fusing drive encoder, IMU and RTK.

Pure (numpy, scipy, filterpy, ``onboard.model``/``msgs``): no drivers, sockets or clocks. The
loop calls ``predict(t, torque)`` each tick, ``update_*`` as samples arrive (each with its own
measurement time) and hands ``estimate().planar`` to the controller once ``health.ready``.
"""

from .estimate import Estimate, EstimatorHealth, Fusion, SensorStats
from .kalman import SENSORS, PlanarEstimator
from .params import EstimatorParams

__all__ = [
    "SENSORS",
    "Estimate",
    "EstimatorHealth",
    "EstimatorParams",
    "Fusion",
    "PlanarEstimator",
    "SensorStats",
]
