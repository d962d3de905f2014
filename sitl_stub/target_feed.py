"""Target feed: what the target's link delivers (rate, noise, latency, dropouts).

The target is measured at t_k = k / rate_hz; each measurement gets Gaussian position and
velocity noise, is lost with probability dropout_prob or inside a scripted target dropout
window, and is delivered latency_s later. D2 encodes a report as GLOBAL_POSITION_INT or
FOLLOW_TARGET (``TargetSpec.message``); this module knows no MAVLink.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from sitl_stub.scenario import FaultSpec, TargetSpec
from sitl_stub.targets import TargetMotion

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TargetReport:
    """One delivered measurement: taken at ``t_meas_s``, due for sending at ``t_send_s``."""

    t_meas_s: float
    pos_enu_m: FloatArray
    vel_enu_m_s: FloatArray
    t_send_s: float


class TargetFeed:
    """``due(t_s)``: reports whose delivery time is <= ``t_s`` and not yet returned, in order.

    Randomness is drawn per measurement in a fixed order (dropout, position, velocity) whether
    or not it is dropped, so the stream for a seed does not depend on the dropout settings'
    effects or on how often ``due`` is called. Pass the runner's ``motion`` (built from its own
    seeded Generator); without it one is built from a child of ``rng``.
    """

    def __init__(
        self,
        spec: TargetSpec,
        faults: FaultSpec,
        rng: np.random.Generator,
        motion: TargetMotion | None = None,
    ) -> None:
        self.spec = spec
        self.faults = faults
        if motion is None:
            (motion_rng,) = rng.spawn(1)
            motion = TargetMotion(spec.motion, motion_rng)
        self.motion = motion
        self._rng = rng
        self._next_k = 0
        self.n_measured = 0
        self.n_dropped = 0

    def _in_dropout(self, t_s: float) -> bool:
        return any(w.start_s <= t_s < w.end_s for w in self.faults.target_dropouts)

    def due(self, t_s: float) -> list[TargetReport]:
        if not math.isfinite(t_s):
            raise ValueError(f"t_s must be finite, got {t_s!r}")
        out: list[TargetReport] = []
        spec = self.spec
        while True:
            t_meas = self._next_k / spec.rate_hz
            t_send = t_meas + spec.latency_s
            if t_send > t_s + 1e-9:
                return out
            self._next_k += 1
            self.n_measured += 1
            u = float(self._rng.random())
            pos_noise = self._rng.standard_normal(3) * spec.pos_noise_std_m
            vel_noise = self._rng.standard_normal(3) * spec.vel_noise_std_m_s
            if u < spec.dropout_prob or self._in_dropout(t_meas):
                self.n_dropped += 1
                continue
            truth = self.motion.truth(t_meas)
            out.append(
                TargetReport(
                    t_meas_s=t_meas,
                    pos_enu_m=truth.pos_enu_m + pos_noise,
                    vel_enu_m_s=truth.vel_enu_m_s + vel_noise,
                    t_send_s=t_send,
                )
            )
