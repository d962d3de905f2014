"""``TargetPrediction``: what every target model forecasts (paper §4.2 STEP 2), and ``shrink``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


@dataclass(frozen=True)
class TargetPrediction:
    """The target at ``t_s``: ENU position/velocity, their covariances, and the Dubins state."""

    t_s: float
    pos_enu_m: Array  # (3,)
    vel_enu_m_s: Array  # (3,)
    pos_cov_m2: Array  # (3, 3)
    vel_cov_m2_s2: Array  # (3, 3)
    speed_m_s: float  # horizontal, >= 0
    speed_std_m_s: float
    heading_rad: float  # ENU, from East, CCW; meaningful only when heading_known
    turn_rate_rad_s: float  # the filter's estimate (forecasts shrink it, see turn_shrink_sigma)
    heading_known: bool  # False while the target is (nearly) stationary or not yet seen moving


def shrink(value: float, var: float, k: float) -> float:
    """``value (1 - k^2 var / value^2)+``: zero within k sigmas, nearly unchanged far outside."""
    if value * value <= k * k * var:
        return 0.0
    return value * (1.0 - k * k * var / (value * value))
