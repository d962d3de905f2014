"""Supervision, "never fight the pilot" (issue 6): every transition in one table.

Each control step the core reduces what it knows to one :class:`Condition` (first match in
priority order: link, mode, armed, vehicle state, target), then looks up
``TABLE[(state, condition)] -> Row(new state, action, status text)``. The table covers every
(state, condition) pair. The supervisor can only choose among :class:`Action` values: there is no
way to arm, change modes or set parameters from here.

Status texts are sent when the row's (state, condition) differs from the previous step's, so a
refusal ("not engaging: target stale") is said once, not every step. A mode change away from the
engage mode maps to DISENGAGED at once (setpoint None); since engaging needs the engage mode,
DISENGAGED is latched until the pilot enters that mode again.

The envelope monitor (``companion/envelope.py``, issue 13) reports a trip as the condition
ENVELOPE: an engaged state goes to TRIPPED at once (setpoint None, CRITICAL text naming the check
and its values), and TRIPPED stays, whatever else happens, until the pilot leaves the engage mode
(then DISENGAGED, from where a fresh entry engages again), as ArduPlane latches a fence breach.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from companion.core_types import StatusText, SupervisionState

S = SupervisionState

# MAV_SEVERITY
CRITICAL = 2
WARNING = 4
NOTICE = 5
INFO = 6

MAX_STATUS_TEXT_CHARS = 50  # STATUSTEXT.text is char[50]


class Condition(Enum):
    """What the inputs say, in priority order (the first one that applies wins)."""

    LINK_DOWN = "link_down"
    NOT_ENGAGE_MODE = "not_engage_mode"
    DISARMED = "disarmed"
    ENVELOPE = "envelope"  # the envelope monitor tripped (only judged while engaged)
    NO_VEHICLE = "no_vehicle"
    NO_TARGET = "no_target"  # estimator never initialised
    TARGET_FRESH = "target_fresh"
    TARGET_STALE = "target_stale"  # older than lost_after_s, prediction still certain enough
    TARGET_LOST = "target_lost"  # stale and the prediction's std is over the bound


class Action(Enum):
    """What the core does with the step: the only outputs supervision can express."""

    NONE = "none"  # send nothing; the autopilot's own timeout takes over
    TRACK = "track"  # §4.2 STEP 1-3 toward the estimate
    PREDICT = "predict"  # the same loop on the estimator's open-loop prediction
    HOLD = "hold"  # LoiterSetpoint at the last good estimate


@dataclass(frozen=True)
class SupervisorInputs:
    """The facts the core hands in each step (all already judged against the config)."""

    link_up: bool
    armed: bool
    in_engage_mode: bool
    vehicle_fresh: bool
    target_known: bool
    target_fresh: bool
    prediction_ok: bool  # predicted position std < target.max_predict_std_m
    envelope_trip: str | None = None  # the monitor's trip text ("envelope: ..."), or None


@dataclass(frozen=True)
class Row:
    new_state: SupervisionState
    action: Action
    severity: int | None = None
    text: str | None = None


def condition_of(i: SupervisorInputs) -> Condition:
    """Reduce the inputs to one condition, first match wins."""
    if not i.link_up:
        return Condition.LINK_DOWN
    if not i.in_engage_mode:
        return Condition.NOT_ENGAGE_MODE
    if not i.armed:
        return Condition.DISARMED
    if i.envelope_trip is not None:
        return Condition.ENVELOPE
    if not i.vehicle_fresh:
        return Condition.NO_VEHICLE
    if not i.target_known:
        return Condition.NO_TARGET
    if i.target_fresh:
        return Condition.TARGET_FRESH
    if i.prediction_ok:
        return Condition.TARGET_STALE
    return Condition.TARGET_LOST


C = Condition
A = Action
_LOST = Row(S.LINK_LOST, A.NONE, WARNING, "link lost: setpoints stopped")
_OFF = Row(S.DISENGAGED, A.NONE)
# The text is the monitor's own (check and values), filled in by Supervisor.step.
ENVELOPE_TEXT = "{envelope}"
_TRIP = Row(S.TRIPPED, A.NONE, CRITICAL, ENVELOPE_TEXT)
_LATCHED = Row(S.TRIPPED, A.NONE)

TABLE: dict[tuple[SupervisionState, Condition], Row] = {
    # DISENGAGED: engage only while armed, in the engage mode, with a fresh target.
    (S.DISENGAGED, C.LINK_DOWN): _LOST,
    (S.DISENGAGED, C.NOT_ENGAGE_MODE): _OFF,
    (S.DISENGAGED, C.DISARMED): Row(S.DISENGAGED, A.NONE, NOTICE, "not engaging: vehicle disarmed"),
    (S.DISENGAGED, C.ENVELOPE): _OFF,  # not judged while disengaged
    (S.DISENGAGED, C.NO_VEHICLE): Row(
        S.DISENGAGED, A.NONE, NOTICE, "not engaging: no vehicle state"
    ),
    (S.DISENGAGED, C.NO_TARGET): Row(S.DISENGAGED, A.NONE, NOTICE, "not engaging: no target yet"),
    (S.DISENGAGED, C.TARGET_FRESH): Row(S.TRACKING, A.TRACK, INFO, "engaged: tracking target"),
    (S.DISENGAGED, C.TARGET_STALE): Row(S.DISENGAGED, A.NONE, NOTICE, "not engaging: target stale"),
    (S.DISENGAGED, C.TARGET_LOST): Row(S.DISENGAGED, A.NONE, NOTICE, "not engaging: target lost"),
    # TRACKING
    (S.TRACKING, C.LINK_DOWN): _LOST,
    (S.TRACKING, C.NOT_ENGAGE_MODE): Row(
        S.DISENGAGED, A.NONE, WARNING, "disengaged: mode changed by pilot"
    ),
    (S.TRACKING, C.DISARMED): Row(S.DISENGAGED, A.NONE, WARNING, "disengaged: vehicle disarmed"),
    (S.TRACKING, C.ENVELOPE): _TRIP,
    (S.TRACKING, C.NO_VEHICLE): Row(
        S.DISENGAGED, A.NONE, WARNING, "disengaged: vehicle state stale"
    ),
    (S.TRACKING, C.NO_TARGET): Row(
        S.DISENGAGED, A.NONE, WARNING, "disengaged: target estimate reset"
    ),
    (S.TRACKING, C.TARGET_FRESH): Row(S.TRACKING, A.TRACK),
    (S.TRACKING, C.TARGET_STALE): Row(
        S.PREDICTING, A.PREDICT, WARNING, "target lost: orbiting predicted position"
    ),
    (S.TRACKING, C.TARGET_LOST): Row(
        S.HOLDING, A.HOLD, WARNING, "target lost: holding at last estimate"
    ),
    # PREDICTING: orbit the prediction while it is certain enough, then hold.
    (S.PREDICTING, C.LINK_DOWN): _LOST,
    (S.PREDICTING, C.NOT_ENGAGE_MODE): Row(
        S.DISENGAGED, A.NONE, WARNING, "disengaged: mode changed by pilot"
    ),
    (S.PREDICTING, C.DISARMED): Row(S.DISENGAGED, A.NONE, WARNING, "disengaged: vehicle disarmed"),
    (S.PREDICTING, C.ENVELOPE): _TRIP,
    (S.PREDICTING, C.NO_VEHICLE): Row(
        S.DISENGAGED, A.NONE, WARNING, "disengaged: vehicle state stale"
    ),
    (S.PREDICTING, C.NO_TARGET): Row(
        S.DISENGAGED, A.NONE, WARNING, "disengaged: target estimate reset"
    ),
    (S.PREDICTING, C.TARGET_FRESH): Row(S.TRACKING, A.TRACK, INFO, "target reacquired: tracking"),
    (S.PREDICTING, C.TARGET_STALE): Row(S.PREDICTING, A.PREDICT),
    (S.PREDICTING, C.TARGET_LOST): Row(
        S.HOLDING, A.HOLD, WARNING, "target lost: holding at last estimate"
    ),
    # HOLDING: loiter at the last good estimate until the target is heard again.
    (S.HOLDING, C.LINK_DOWN): _LOST,
    (S.HOLDING, C.NOT_ENGAGE_MODE): Row(
        S.DISENGAGED, A.NONE, WARNING, "disengaged: mode changed by pilot"
    ),
    (S.HOLDING, C.DISARMED): Row(S.DISENGAGED, A.NONE, WARNING, "disengaged: vehicle disarmed"),
    (S.HOLDING, C.ENVELOPE): _TRIP,
    (S.HOLDING, C.NO_VEHICLE): Row(
        S.DISENGAGED, A.NONE, WARNING, "disengaged: vehicle state stale"
    ),
    (S.HOLDING, C.NO_TARGET): Row(
        S.DISENGAGED, A.NONE, WARNING, "disengaged: target estimate reset"
    ),
    (S.HOLDING, C.TARGET_FRESH): Row(S.TRACKING, A.TRACK, INFO, "target reacquired: tracking"),
    (S.HOLDING, C.TARGET_STALE): Row(S.HOLDING, A.HOLD),
    (S.HOLDING, C.TARGET_LOST): Row(S.HOLDING, A.HOLD),
    # LINK_LOST: resume only if the engage conditions hold again.
    (S.LINK_LOST, C.LINK_DOWN): Row(S.LINK_LOST, A.NONE),
    (S.LINK_LOST, C.NOT_ENGAGE_MODE): Row(S.DISENGAGED, A.NONE, INFO, "link regained: disengaged"),
    (S.LINK_LOST, C.DISARMED): Row(S.DISENGAGED, A.NONE, INFO, "link regained: vehicle disarmed"),
    (S.LINK_LOST, C.ENVELOPE): Row(S.LINK_LOST, A.NONE),  # not judged while disengaged
    (S.LINK_LOST, C.NO_VEHICLE): Row(S.DISENGAGED, A.NONE, INFO, "link regained: no vehicle state"),
    (S.LINK_LOST, C.NO_TARGET): Row(S.DISENGAGED, A.NONE, INFO, "link regained: no target yet"),
    (S.LINK_LOST, C.TARGET_FRESH): Row(S.TRACKING, A.TRACK, INFO, "link regained: tracking target"),
    (S.LINK_LOST, C.TARGET_STALE): Row(S.DISENGAGED, A.NONE, INFO, "link regained: target stale"),
    (S.LINK_LOST, C.TARGET_LOST): Row(S.DISENGAGED, A.NONE, INFO, "link regained: target lost"),
    # TRIPPED: latched; only the pilot leaving the engage mode releases it (a fresh entry then
    # engages from DISENGAGED). A link loss or disarm does not: nothing is sent either way.
    (S.TRIPPED, C.LINK_DOWN): _LATCHED,
    (S.TRIPPED, C.NOT_ENGAGE_MODE): Row(
        S.DISENGAGED, A.NONE, INFO, "envelope trip cleared: mode changed"
    ),
    (S.TRIPPED, C.DISARMED): _LATCHED,
    (S.TRIPPED, C.ENVELOPE): _LATCHED,
    (S.TRIPPED, C.NO_VEHICLE): _LATCHED,
    (S.TRIPPED, C.NO_TARGET): _LATCHED,
    (S.TRIPPED, C.TARGET_FRESH): _LATCHED,
    (S.TRIPPED, C.TARGET_STALE): _LATCHED,
    (S.TRIPPED, C.TARGET_LOST): _LATCHED,
}


@dataclass(frozen=True)
class Decision:
    state: SupervisionState
    condition: Condition
    action: Action
    status_texts: tuple[StatusText, ...]


class Supervisor:
    """The state machine; pure: its only memory is the previous (state, condition)."""

    def __init__(self) -> None:
        self.state = SupervisionState.DISENGAGED
        self._last: tuple[SupervisionState, Condition] | None = None

    def step(self, inputs: SupervisorInputs) -> Decision:
        """One lookup in :data:`TABLE`; a status text only when (state, condition) changed."""
        cond = condition_of(inputs)
        key = (self.state, cond)
        row = TABLE[key]
        texts: tuple[StatusText, ...] = ()
        if row.text is not None and row.severity is not None and key != self._last:
            text = row.text.format(envelope=inputs.envelope_trip or "envelope: tripped")
            texts = (StatusText(row.severity, text[:MAX_STATUS_TEXT_CHARS]),)
        self._last = (row.new_state, cond)
        self.state = row.new_state
        return Decision(row.new_state, cond, row.action, texts)
