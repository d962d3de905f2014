"""The wind, and the true-airspeed scale of the autopilot's reported airspeed.

Autopilots report an equivalent or calibrated airspeed, not the true one:
- ArduPilot: VFR_HUD.airspeed is ``AP_Airspeed::get_airspeed()``, an EAS
  (``GCS_MAVLINK::vfr_hud_airspeed``); ArduPlane SITL's plane flies 22 m/s EAS at 23.5 m/s true.
- PX4: VFR_HUD.airspeed is ``airspeed_validated.calibrated_airspeed_m_s`` (``streams/VFR_HUD.hpp``).

The wind triangle needs the true airspeed k a (k = EAS2TAS, about 1.07 at 780 m AMSL). Read as
true, the reported one leaves a fake wind of (k - 1) a along the heading, which turns with the
orbit: around a convoy at 25 % of V it moved ``radius: auto`` by +-8 m every lap.

Model: v_ground = k a e(heading) + W, linear in (k, W_E, W_N), solved by weighted least
squares over an exponential window of ``WINDOW_S``, with a prior k0 = V / a (the configured
true airspeed is what the aircraft flies) weighing ``PRIOR_S`` seconds of data: in straight
flight k and the along-track wind cannot be told apart and the configuration is believed; an
orbit sweeps the heading through every direction and measures k. The window spans laps: the
nose is not the air velocity's direction (ArduPlane SITL's plane slips in its turns, ~0.6 m/s
across the nose), and that error turns with the heading, so it averages out over a lap instead
of rotating the wind estimate with the orbit. Until the window holds ``MATURE_S`` of data the
wind is faded in from zero (from ``MATURE_S / 3``): fitted on the first, partial turns of an
approach it was 2.4 m/s off on real ArduPlane SITL, and C_{t+t*} = z(t + t*) - W t* then moved
the planned circle by 50 m. Pure: time is handed in.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from companion.validation import finite, finite_floats, positive

Vec2 = NDArray[np.float64]

WINDOW_S = 60.0  # longer than a lap (35 s at R 130 m, 23.5 m/s); the mean wind changes slowly
PRIOR_S = 2.0  # the prior k0 = V / a weighs as much as this many seconds of data
WIND_PRIOR_S = 1e-6  # a faint prior W = 0, only to keep the normal equations regular
FIRST_SAMPLE_S = 0.1  # the first sample, with no interval before it, weighs this long
MATURE_S = 30.0  # the wind is used in full from this much data on (about a lap)
PRIOR_FROM_S = 0.25  # the prior's airspeed: its mean over the engagement's first instants
SCALE_LIMITS = (0.5, 4.0)  # EAS2TAS from a sea-level sensor error to about 22 km altitude
MAX_GAP_S = 1.0  # a longer gap between samples weighs as this long
SOLVE_PERIOD_S = 0.2  # the fit is re-solved at 5 Hz (the sums take every sample)


class WindEstimator:
    """W and k from (ground velocity, heading, reported airspeed) samples."""

    def __init__(self, airspeed_m_s: float) -> None:
        self._v = positive("airspeed_m_s", airspeed_m_s)
        self.reset()

    def reset(self) -> None:
        self._t_s: float | None = None
        # The normal equations' sums, sum dt H^T H and sum dt H^T v_g, as scalars: H^T H =
        # [[a^2, a c, a s], [a c, 1, 0], [a s, 0, 1]] (c, s of the heading), whose (1, 1) and
        # (2, 2) entries are the weight itself; H^T v_g = [a (c v_E + s v_N), v_E, v_N].
        self._m00 = self._m01 = self._m02 = 0.0
        self._b0 = self._b1 = self._b2 = 0.0
        self._weight_s = 0.0
        self._airspeed_mean: float | None = None
        self._solved_t_s: float | None = None
        self._mean_weight_s = 0.0
        self._scale: float | None = None
        self._wind: Vec2 | None = None

    @property
    def wind_enu_m_s(self) -> Vec2 | None:
        """The wind (E, N) over the window, faded in over the first ``MATURE_S`` of data, or
        None before the first sample."""
        if self._wind is None:
            return None
        fade = min(max((self._weight_s - MATURE_S / 3.0) / (MATURE_S * 2.0 / 3.0), 0.0), 1.0)
        return fade * self._wind

    @property
    def airspeed_scale(self) -> float | None:
        """k: true airspeed / reported airspeed, or None before the first sample."""
        return self._scale

    def update(
        self, t_s: float, vel_enu_m_s: ArrayLike, heading_rad: float, airspeed_m_s: float
    ) -> None:
        t = finite("t_s", t_s)
        vg = finite_floats("vel_enu_m_s", vel_enu_m_s)
        th = finite("heading_rad", heading_rad)
        a = finite("airspeed_m_s", airspeed_m_s)
        if a <= 0.0:
            return  # no airspeed: nothing to say about the wind
        dt = FIRST_SAMPLE_S if self._t_s is None else min(max(t - self._t_s, 0.0), MAX_GAP_S)
        self._t_s = t
        forget = math.exp(-dt / WINDOW_S)
        ac, as_ = a * math.cos(th), a * math.sin(th)
        ve, vn = vg[0], vg[1]
        self._m00 = forget * self._m00 + dt * (ac * ac + as_ * as_)
        self._m01 = forget * self._m01 + dt * ac
        self._m02 = forget * self._m02 + dt * as_
        self._b0 = forget * self._b0 + dt * (ac * ve + as_ * vn)
        self._b1 = forget * self._b1 + dt * ve
        self._b2 = forget * self._b2 + dt * vn
        self._weight_s = forget * self._weight_s + dt
        if self._airspeed_mean is None:
            self._airspeed_mean, self._mean_weight_s = a, FIRST_SAMPLE_S
        elif self._mean_weight_s < PRIOR_FROM_S:
            # k0 = V / (the airspeed at the engagement, the autopilot's own cruise), then
            # fixed: a prior that followed the reported airspeed would scale a real loss of
            # airspeed back up to V (averaged over 5 s, it hid PX4's fixed-thrust slow-down
            # from the envelope's floor on real SITL: tripped late, 20 m lower, by the turn).
            self._mean_weight_s += dt
            self._airspeed_mean += (dt / self._mean_weight_s) * (a - self._airspeed_mean)
        if self._solved_t_s is None or not 0.0 <= t - self._solved_t_s < SOLVE_PERIOD_S:
            self._solve(self._airspeed_mean)
            self._solved_t_s = t

    def _solve(self, airspeed_mean_m_s: float) -> None:
        """The normal equations with their prior, M x = b for x = (k, W_E, W_N), by the Schur
        complement of W's diagonal block d = w + WIND_PRIOR_S: k first, then W = (b_W - m_kW k)
        / d. M is positive definite (the prior on k is > 0), so d and k's pivot are > 0."""
        k0 = self._v / airspeed_mean_m_s
        p0 = PRIOR_S * airspeed_mean_m_s**2
        w = self._weight_s
        d = w + WIND_PRIOR_S
        m01, m02, b1, b2 = self._m01, self._m02, self._b1, self._b2
        pivot = self._m00 + p0 - (m01 * m01 + m02 * m02) / d
        if not pivot > 0.0:  # only through overflow or NaN: keep the last estimate
            return
        k_fit = (self._b0 + p0 * k0 - (m01 * b1 + m02 * b2) / d) / pivot
        we, wn = (b1 - m01 * k_fit) / d, (b2 - m02 * k_fit) / d
        if not (math.isfinite(k_fit) and math.isfinite(we) and math.isfinite(wn)):
            return  # keep the last estimate
        k = min(max(k_fit, SCALE_LIMITS[0]), SCALE_LIMITS[1])
        if k != k_fit:
            # at a bound: the wind that goes with the bounded scale
            g = max(w, 1e-9)
            we, wn = (b1 - m01 * k) / g, (b2 - m02 * k) / g
        self._scale, self._wind = k, np.array([we, wn])
