"""Supervision table (issue 6 "never fight the pilot"): every row's behaviour, one test each."""

from __future__ import annotations

import ast
import inspect
from dataclasses import replace

import pytest

from companion import supervisor as sup
from companion.core_types import SupervisionState as S
from companion.supervisor import (
    TABLE,
    Action,
    Condition,
    Supervisor,
    SupervisorInputs,
    condition_of,
)

ALL_GOOD = SupervisorInputs(
    link_up=True,
    armed=True,
    in_engage_mode=True,
    vehicle_fresh=True,
    target_known=True,
    target_fresh=True,
    prediction_ok=True,
)

# Inputs that produce each condition (first match wins in condition_of).
INPUTS_FOR = {
    Condition.LINK_DOWN: replace(ALL_GOOD, link_up=False),
    Condition.NOT_ENGAGE_MODE: replace(ALL_GOOD, in_engage_mode=False),
    Condition.DISARMED: replace(ALL_GOOD, armed=False),
    Condition.ENVELOPE: replace(ALL_GOOD, envelope_trip="envelope: height 55 m outside 68..128 m"),
    Condition.NO_VEHICLE: replace(ALL_GOOD, vehicle_fresh=False),
    Condition.NO_TARGET: replace(ALL_GOOD, target_known=False, target_fresh=False),
    Condition.TARGET_FRESH: ALL_GOOD,
    Condition.TARGET_STALE: replace(ALL_GOOD, target_fresh=False),
    Condition.TARGET_LOST: replace(ALL_GOOD, target_fresh=False, prediction_ok=False),
}

# How to drive a fresh Supervisor into each state with real inputs (no poking at internals).
PATH_TO = {
    S.DISENGAGED: [],
    S.TRACKING: [Condition.TARGET_FRESH],
    S.PREDICTING: [Condition.TARGET_FRESH, Condition.TARGET_STALE],
    S.HOLDING: [Condition.TARGET_FRESH, Condition.TARGET_LOST],
    S.LINK_LOST: [Condition.LINK_DOWN],
    S.TRIPPED: [Condition.TARGET_FRESH, Condition.ENVELOPE],
}

# The behaviour each row must have, written independently of TABLE: (new state, action, text?).
EXPECTED = {
    (S.DISENGAGED, Condition.LINK_DOWN): (S.LINK_LOST, Action.NONE, True),
    (S.DISENGAGED, Condition.NOT_ENGAGE_MODE): (S.DISENGAGED, Action.NONE, False),
    (S.DISENGAGED, Condition.DISARMED): (S.DISENGAGED, Action.NONE, True),
    (S.DISENGAGED, Condition.ENVELOPE): (S.DISENGAGED, Action.NONE, False),
    (S.DISENGAGED, Condition.NO_VEHICLE): (S.DISENGAGED, Action.NONE, True),
    (S.DISENGAGED, Condition.NO_TARGET): (S.DISENGAGED, Action.NONE, True),
    (S.DISENGAGED, Condition.TARGET_FRESH): (S.TRACKING, Action.TRACK, True),
    (S.DISENGAGED, Condition.TARGET_STALE): (S.DISENGAGED, Action.NONE, True),
    (S.DISENGAGED, Condition.TARGET_LOST): (S.DISENGAGED, Action.NONE, True),
    (S.TRACKING, Condition.LINK_DOWN): (S.LINK_LOST, Action.NONE, True),
    (S.TRACKING, Condition.NOT_ENGAGE_MODE): (S.DISENGAGED, Action.NONE, True),
    (S.TRACKING, Condition.DISARMED): (S.DISENGAGED, Action.NONE, True),
    (S.TRACKING, Condition.ENVELOPE): (S.TRIPPED, Action.NONE, True),
    (S.TRACKING, Condition.NO_VEHICLE): (S.DISENGAGED, Action.NONE, True),
    (S.TRACKING, Condition.NO_TARGET): (S.DISENGAGED, Action.NONE, True),
    (S.TRACKING, Condition.TARGET_FRESH): (S.TRACKING, Action.TRACK, False),
    (S.TRACKING, Condition.TARGET_STALE): (S.PREDICTING, Action.PREDICT, True),
    (S.TRACKING, Condition.TARGET_LOST): (S.HOLDING, Action.HOLD, True),
    (S.PREDICTING, Condition.LINK_DOWN): (S.LINK_LOST, Action.NONE, True),
    (S.PREDICTING, Condition.NOT_ENGAGE_MODE): (S.DISENGAGED, Action.NONE, True),
    (S.PREDICTING, Condition.DISARMED): (S.DISENGAGED, Action.NONE, True),
    (S.PREDICTING, Condition.ENVELOPE): (S.TRIPPED, Action.NONE, True),
    (S.PREDICTING, Condition.NO_VEHICLE): (S.DISENGAGED, Action.NONE, True),
    (S.PREDICTING, Condition.NO_TARGET): (S.DISENGAGED, Action.NONE, True),
    (S.PREDICTING, Condition.TARGET_FRESH): (S.TRACKING, Action.TRACK, True),
    (S.PREDICTING, Condition.TARGET_STALE): (S.PREDICTING, Action.PREDICT, False),
    (S.PREDICTING, Condition.TARGET_LOST): (S.HOLDING, Action.HOLD, True),
    (S.HOLDING, Condition.LINK_DOWN): (S.LINK_LOST, Action.NONE, True),
    (S.HOLDING, Condition.NOT_ENGAGE_MODE): (S.DISENGAGED, Action.NONE, True),
    (S.HOLDING, Condition.DISARMED): (S.DISENGAGED, Action.NONE, True),
    (S.HOLDING, Condition.ENVELOPE): (S.TRIPPED, Action.NONE, True),
    (S.HOLDING, Condition.NO_VEHICLE): (S.DISENGAGED, Action.NONE, True),
    (S.HOLDING, Condition.NO_TARGET): (S.DISENGAGED, Action.NONE, True),
    (S.HOLDING, Condition.TARGET_FRESH): (S.TRACKING, Action.TRACK, True),
    (S.HOLDING, Condition.TARGET_STALE): (S.HOLDING, Action.HOLD, False),
    (S.HOLDING, Condition.TARGET_LOST): (S.HOLDING, Action.HOLD, False),
    (S.LINK_LOST, Condition.LINK_DOWN): (S.LINK_LOST, Action.NONE, False),
    (S.LINK_LOST, Condition.NOT_ENGAGE_MODE): (S.DISENGAGED, Action.NONE, True),
    (S.LINK_LOST, Condition.DISARMED): (S.DISENGAGED, Action.NONE, True),
    (S.LINK_LOST, Condition.ENVELOPE): (S.LINK_LOST, Action.NONE, False),
    (S.LINK_LOST, Condition.NO_VEHICLE): (S.DISENGAGED, Action.NONE, True),
    (S.LINK_LOST, Condition.NO_TARGET): (S.DISENGAGED, Action.NONE, True),
    (S.LINK_LOST, Condition.TARGET_FRESH): (S.TRACKING, Action.TRACK, True),
    (S.LINK_LOST, Condition.TARGET_STALE): (S.DISENGAGED, Action.NONE, True),
    (S.LINK_LOST, Condition.TARGET_LOST): (S.DISENGAGED, Action.NONE, True),
    # TRIPPED: latched whatever happens, until the pilot leaves the engage mode
    (S.TRIPPED, Condition.LINK_DOWN): (S.TRIPPED, Action.NONE, False),
    (S.TRIPPED, Condition.NOT_ENGAGE_MODE): (S.DISENGAGED, Action.NONE, True),
    (S.TRIPPED, Condition.DISARMED): (S.TRIPPED, Action.NONE, False),
    (S.TRIPPED, Condition.ENVELOPE): (S.TRIPPED, Action.NONE, False),
    (S.TRIPPED, Condition.NO_VEHICLE): (S.TRIPPED, Action.NONE, False),
    (S.TRIPPED, Condition.NO_TARGET): (S.TRIPPED, Action.NONE, False),
    (S.TRIPPED, Condition.TARGET_FRESH): (S.TRIPPED, Action.NONE, False),
    (S.TRIPPED, Condition.TARGET_STALE): (S.TRIPPED, Action.NONE, False),
    (S.TRIPPED, Condition.TARGET_LOST): (S.TRIPPED, Action.NONE, False),
}


def supervisor_in(state: S) -> Supervisor:
    s = Supervisor()
    for cond in PATH_TO[state]:
        s.step(INPUTS_FOR[cond])
    assert s.state is state
    return s


def test_table_covers_every_state_condition_pair_once() -> None:
    assert set(TABLE) == {(s, c) for s in S for c in Condition}
    assert set(EXPECTED) == set(TABLE)


@pytest.mark.parametrize("cond", list(Condition))
def test_condition_of_picks_the_condition(cond: Condition) -> None:
    assert condition_of(INPUTS_FOR[cond]) is cond


@pytest.mark.parametrize(("state", "cond"), list(EXPECTED), ids=lambda v: v.name)
def test_row(state: S, cond: Condition) -> None:
    new_state, action, has_text = EXPECTED[(state, cond)]
    s = supervisor_in(state)
    d = s.step(INPUTS_FOR[cond])
    assert (d.state, d.action, s.state) == (new_state, action, new_state)
    assert bool(d.status_texts) == has_text
    for t in d.status_texts:
        assert 0 <= t.severity <= 7
        assert 0 < len(t.text) <= sup.MAX_STATUS_TEXT_CHARS
    # Only engaged states command anything: no setpoint outside TRACKING/PREDICTING/HOLDING.
    if new_state in (S.DISENGAGED, S.LINK_LOST, S.TRIPPED):
        assert action is Action.NONE
    # Said once: the same inputs again give no second text (a refusal is not repeated).
    again = s.step(INPUTS_FOR[cond])
    if again.state == d.state:
        assert again.status_texts == ()


def test_mode_change_away_stops_at_once_and_latches_until_fresh_entry() -> None:
    s = supervisor_in(S.TRACKING)
    d = s.step(INPUTS_FOR[Condition.NOT_ENGAGE_MODE])
    assert d.action is Action.NONE and d.status_texts[0].text.startswith("disengaged")
    for _ in range(5):  # target fresh, armed, but not in the engage mode: stays off
        assert s.step(INPUTS_FOR[Condition.NOT_ENGAGE_MODE]).action is Action.NONE
    assert s.step(ALL_GOOD).state is S.TRACKING  # the pilot entered the mode again


def test_envelope_trip_is_critical_names_the_check_and_latches_until_reentry() -> None:
    trip = INPUTS_FOR[Condition.ENVELOPE]
    for state in (S.TRACKING, S.PREDICTING, S.HOLDING):
        s = supervisor_in(state)
        d = s.step(trip)
        assert d.state is S.TRIPPED and d.action is Action.NONE
        assert [(t.severity, t.text) for t in d.status_texts] == [
            (sup.CRITICAL, trip.envelope_trip)
        ]
    s = supervisor_in(S.TRIPPED)
    for cond in (Condition.TARGET_FRESH, Condition.LINK_DOWN, Condition.TARGET_FRESH):
        assert s.step(INPUTS_FOR[cond]).action is Action.NONE  # a link loss does not release it
    assert s.step(INPUTS_FOR[Condition.NOT_ENGAGE_MODE]).state is S.DISENGAGED
    assert s.step(ALL_GOOD).state is S.TRACKING  # the pilot entered the engage mode again


def test_link_regained_resumes_only_when_engage_conditions_hold() -> None:
    s = supervisor_in(S.TRACKING)
    s.step(INPUTS_FOR[Condition.LINK_DOWN])
    d = s.step(INPUTS_FOR[Condition.NOT_ENGAGE_MODE])
    assert d.state is S.DISENGAGED and "regained" in d.status_texts[0].text
    s2 = supervisor_in(S.PREDICTING)
    s2.step(INPUTS_FOR[Condition.LINK_DOWN])
    assert s2.step(INPUTS_FOR[Condition.TARGET_STALE]).state is S.DISENGAGED


def test_supervisor_cannot_express_arm_mode_or_param_commands() -> None:
    assert {a.value for a in Action} == {"none", "track", "predict", "hold"}
    src = inspect.getsource(sup)
    names = {n.id for n in ast.walk(ast.parse(src)) if isinstance(n, ast.Name)}
    names |= {n.attr for n in ast.walk(ast.parse(src)) if isinstance(n, ast.Attribute)}
    for forbidden in ("arm", "set_mode", "PARAM_SET", "param_set", "command_long"):
        assert forbidden not in names
