"""``ForecastSkill``: what each IMM model's forecasts were worth, and the weights they earn.

The model probabilities of an IMM score one-step fits, and the best one-step fit is not the best
forecaster far ahead: on an S-curve the locally best model, a turn, is the worst one 20 s out.
So every model's forecasts at the horizons ``SKILL_HORIZONS_S`` are filed, scored when their
time comes against the estimate then, and the errors' cross-moments S_jk = E[e_j . e_k] are kept
with exponential forgetting, also per regime (the model probabilities when the forecast was
made, as soft labels: what a turn's forecast is worth depends on whether a turn was under way).

The weights at a horizon are the least-squares combination of the forecasts (Granger and
Ramanathan), shrunk towards the model probabilities: w minimises w^T S w + lam |w - mu|^2 with
sum(w) = 1, lam = ``SKILL_RIDGE`` x the mean squared error. With no record they are the
probabilities, the textbook IMM forecast; a weight may be negative, a model erring the same way
as a better one used against it. Between 0 s (the probabilities) and the scored horizons the
weights are interpolated in log h. The record also gives the combination's expected squared
error (``expected_mse_m2``), the forecast's covariance (``imm_forecast``). A young record is a
plain mean of its scores; forgetting starts once it holds more than 1 / (1 - e^(-0.5 / 60)).
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections import deque

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

SKILL_HORIZONS_S = (5.0, 10.0, 20.0, 40.0, 60.0)
SKILL_STRIDE_S = 0.5  # a forecast is filed for scoring at most this often
SKILL_FORGET_S = 60.0  # time constant of the scores' forgetting
BORROW_ABOVE_S = 20.0  # a horizon above this borrows the next shorter one's weights until scored
SKILL_MIN_SCORES = 10  # fewer scores at a horizon: the probabilities are used there
REGIME_MIN_MASS = 5.0  # a regime's record is used once it holds this many (soft) scores
SKILL_RIDGE = 0.15  # shrinkage towards the probabilities, in units of the mean squared error
TIE_M2 = 1.0  # added to S's diagonal: scores at the noise level are ties


class ForecastSkill:
    """Each model's record at the horizons ``SKILL_HORIZONS_S``, pooled and per regime."""

    def __init__(self, n_models: int) -> None:
        self.horizons_s = np.array(SKILL_HORIZONS_S)
        nh = len(SKILL_HORIZONS_S)
        self.n_models = n_models
        self.cross_m2 = np.zeros((nh, n_models, n_models))
        self.n_scores = np.zeros(nh, dtype=np.int64)
        self.regime_cross_m2 = np.zeros((nh, n_models, n_models, n_models))
        self.regime_mass = np.zeros((nh, n_models))
        self._pending: list[deque[tuple[float, Array, Array]]] = [deque() for _ in range(nh)]
        self._t_filed_s = -math.inf
        self._rows: Array | None = None  # weights per horizon for the current probabilities
        self._mse: Array | None = None  # and their expected squared errors
        self._rows_list: list[list[float]] | None = None  # the weights as floats
        self._known: list[tuple[float, float]] = []  # (horizon, mse) of the scored horizons

    def due(self, t_s: float) -> bool:
        return t_s - self._t_filed_s >= SKILL_STRIDE_S

    def file(self, t_s: float, forecasts: Array, probabilities: Array) -> None:
        """Keep the models' forecasts (horizons, models, 2) made at ``t_s`` for scoring."""
        for k, h in enumerate(SKILL_HORIZONS_S):
            self._pending[k].append((t_s + h, forecasts[k], probabilities))
        self._t_filed_s = t_s

    def score(self, t_s: float, pos_m: Array, vel_m_s: Array) -> None:
        """Score the forecasts now due against the estimate (``pos_m``, ``vel_m_s``) at t_s."""
        a = 1.0 - math.exp(-SKILL_STRIDE_S / SKILL_FORGET_S)
        for k, pend in enumerate(self._pending):
            while pend and pend[0][0] <= t_s:
                t_due, fc, mu = pend.popleft()
                err = fc - (pos_m - (t_s - t_due) * vel_m_s)
                e2 = err @ err.T
                # The plain mean of the first scores, forgetting after: an average started
                # at zero would read a young record as small errors.
                self.n_scores[k] += 1
                self.cross_m2[k] += max(a, 1.0 / self.n_scores[k]) * (e2 - self.cross_m2[k])
                self.regime_mass[k] += mu
                mass = self.regime_mass[k]
                rate = np.maximum(a, 1.0 / np.maximum(mass, 1e-12)) * mu  # mu = 0: unchanged
                ar = rate[:, None, None]
                self.regime_cross_m2[k] += ar * (e2[None] - self.regime_cross_m2[k])
        self._rows = self._mse = None  # each update scores, and changes the probabilities

    def _solve(self, ks: NDArray[np.intp], mu: Array) -> tuple[Array, Array]:
        """(weights (len(ks), m), their expected squared errors in m^2) at the horizons ``ks``
        for the model probabilities ``mu``, all in one batched solve: w minimises
        w^T S w + lam |w - mu|^2 with sum(w) = 1 (the module docstring), S the record of the
        regimes the target may be in now and the pooled one for the rest. A horizon whose
        solution is not finite (a broken record) gets ``mu`` and nan."""
        m = self.n_models
        pk = mu[None, :] * (self.regime_mass[ks] >= REGIME_MIN_MASS)
        cross = (
            np.einsum("kr,krab->kab", pk, self.regime_cross_m2[ks])
            + (1.0 - pk.sum(axis=1))[:, None, None] * self.cross_m2[ks]
        )
        lam = SKILL_RIDGE * np.trace(cross, axis1=1, axis2=2) / m + TIE_M2
        rhs = np.empty((len(ks), m, 2))
        rhs[:, :, 0] = lam[:, None] * mu[None, :]
        rhs[:, :, 1] = 1.0
        sol = np.linalg.solve(cross + lam[:, None, None] * np.eye(m), rhs)
        av, bv = sol[:, :, 0], sol[:, :, 1]
        w = av + ((1.0 - av.sum(axis=1)) / bv.sum(axis=1))[:, None] * bv
        mse = np.einsum("ka,kab,kb->k", w, cross, w)
        ok = np.all(np.isfinite(w), axis=1)  # never a forecast from a broken record
        return np.where(ok[:, None], w, mu[None, :]), np.where(ok, mse, math.nan)

    def _table(self, mu: Array) -> tuple[Array, Array]:
        """Weights and expected squared errors per horizon (cached until the next score).

        A horizon with fewer than ``SKILL_MIN_SCORES`` scores has the probabilities, and no
        error; one above ``BORROW_ABOVE_S`` with no record yet borrows the next shorter one's
        weights (its record starts h after the track does); its error stays unknown."""
        if self._rows is None or self._mse is None:
            nh = len(SKILL_HORIZONS_S)
            scored = self.n_scores >= SKILL_MIN_SCORES
            rows = np.tile(mu, (nh, 1))
            mse = np.full(nh, math.nan)
            ks = np.flatnonzero(scored)
            if len(ks):
                rows[ks], mse[ks] = self._solve(ks, mu)
            for k in range(1, nh):
                if not scored[k] and SKILL_HORIZONS_S[k] > BORROW_ABOVE_S:
                    rows[k] = rows[k - 1]
            self._rows, self._mse, self._rows_list = rows, mse, None
            self._known = [
                (h, max(float(e), 1e-9))
                for h, e in zip(SKILL_HORIZONS_S, mse.tolist(), strict=True)
                if e == e
            ]
        return self._rows, self._mse

    def _bracket(self, h_s: float) -> tuple[int, float]:
        """(k, f): h_s lies a fraction f (in log h) from horizon k to k + 1 (k = -1: below)."""
        hs = SKILL_HORIZONS_S
        if h_s <= hs[0]:
            return -1, max(h_s, 0.0) / hs[0]
        if h_s >= hs[-1]:
            return len(hs) - 1, 0.0
        k = bisect.bisect_left(hs, h_s) - 1
        return k, math.log(h_s / hs[k]) / math.log(hs[k + 1] / hs[k])

    def weights(self, h_s: float, mu: Array) -> Array:
        """Mixing weights (sum 1) at horizon ``h_s`` for the model probabilities ``mu``: mu at
        0 s, interpolated in log h between the horizons, the longest's beyond."""
        return np.array(self.weights_list(h_s, mu))

    def weights_list(self, h_s: float, mu: Array) -> list[float]:
        """:meth:`weights` as floats, bit for bit (the scalar forecasts read them so)."""
        rows, _ = self._table(mu)
        if self._rows_list is None:
            self._rows_list = rows.tolist()
        k, f = self._bracket(h_s)
        lo = mu.tolist() if k < 0 else self._rows_list[k]
        hi = self._rows_list[k + 1] if k + 1 < len(rows) else self._rows_list[k]
        g = 1.0 - f
        return [g * a + f * b for a, b in zip(lo, hi, strict=True)]

    def expected_mse_m2(self, h_s: float, mu: Array) -> float | None:
        """The combined forecast's squared horizontal error at ``h_s`` as scored against the
        estimate (m^2), or None before any horizon has a record: linear from 0 at 0 s to the
        first scored horizon, log-log between scored ones, growing as h^3 beyond the last (a
        turn-rate error grows the error variance faster than h^2: the bench measured
        h^2 to h^2.8 between 20 and 60 s)."""
        self._table(mu)
        known = self._known
        if not known:
            return None
        h0, e0 = known[0]
        if h_s <= h0:
            return max(h_s, 0.0) / h0 * e0
        for (ha, ea), (hb, eb) in itertools.pairwise(known):
            if h_s <= hb:
                f = math.log(h_s / ha) / math.log(hb / ha)
                return math.exp((1.0 - f) * math.log(ea) + f * math.log(eb))
        hl, el = known[-1]
        return el * (h_s / hl) ** 3
