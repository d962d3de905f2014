"""Bad input: every message type of the dialect with random (and NaN/extreme) fields, addressed to
the vehicle, must be ignored or refused without an internal error (issue 5, "Bad input")."""

from __future__ import annotations

import numpy as np
import pytest

from tests.sitl.conftest import MAV, Harness, hale_vehicle, scenario_dict

pytestmark = pytest.mark.timeout(60)

_INT_RANGES = {
    "int8_t": (-128, 127),
    "uint8_t": (0, 255),
    "int16_t": (-32768, 32767),
    "uint16_t": (0, 65535),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint32_t": (0, 2**32 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
    "uint64_t": (0, 2**64 - 1),
}
_HANDLED = (
    "COMMAND_LONG",
    "COMMAND_INT",
    "SET_MODE",
    "TIMESYNC",
    "SET_ATTITUDE_TARGET",
    "SET_POSITION_TARGET_GLOBAL_INT",
    "SET_POSITION_TARGET_LOCAL_NED",
    "MISSION_ITEM_INT",
    "MISSION_ITEM",
    "REQUEST_DATA_STREAM",
    "PARAM_REQUEST_READ",
    "PARAM_REQUEST_LIST",
    "MISSION_REQUEST_LIST",
)
_COMMANDS = (176, 400, 511, 510, 512, 520, 410, 20, 246, 192, 34, 43000, 43001, 178, 186, 17, 300)
_FLOATS = (0.0, 1.0, -1.0, float("nan"), float("inf"), 1e30, -1e-30)


def _value(rng: np.random.Generator, ftype: str, length: int, name: str) -> object:
    def one() -> object:
        if ftype in ("float", "double"):
            return (
                float(_FLOATS[rng.integers(len(_FLOATS))])
                if rng.random() < 0.5
                else float(rng.normal(0.0, 1e3))
            )
        if ftype == "char":
            return b"X"
        lo, hi = _INT_RANGES[ftype]
        if name in ("target_system",):
            return 1 if rng.random() < 0.8 else int(rng.integers(0, 256))
        if name in ("target_component",):
            return int(rng.choice([0, 1, 1, 190]))
        pick = rng.random()
        if pick < 0.3:
            return lo if rng.random() < 0.5 else hi
        return int(rng.integers(max(lo, -(2**31)), min(hi, 2**31 - 1), endpoint=True))

    if ftype == "char":
        return b"FUZZ"[: max(1, length)] if length else b"F"
    if length:
        return [one() for _ in range(length)]
    return one()


def _random_message(rng: np.random.Generator, cls: type) -> object:
    args = []
    for name, ftype, length in zip(
        cls.fieldnames,
        cls.fieldtypes,
        [
            cls.array_lengths[cls.ordered_fieldnames.index(n)] if n in cls.ordered_fieldnames else 0
            for n in cls.fieldnames
        ],
        strict=True,
    ):
        args.append(_value(rng, ftype, length, name))
    return cls(*args)


@pytest.mark.parametrize("profile", ["ardupilot", "px4"])
def test_random_messages_of_every_type_never_break_the_autopilot(profile: str) -> None:
    rng = np.random.default_rng(7)
    h = Harness(scenario_dict(hale_vehicle(profile)))
    h.run(1.0, decode=False)
    classes = sorted(MAV.mavlink_map.values(), key=lambda c: c.id)
    handled = [c for c in classes if c.msgname in _HANDLED]
    sent = 0
    for _ in range(3):
        for cls in classes + handled * 30:
            try:
                msg = _random_message(rng, cls)
                if cls.msgname in ("COMMAND_LONG", "COMMAND_INT") and rng.random() < 0.8:
                    msg.command = int(rng.choice(_COMMANDS))
                frame = msg.pack(h.enc)
            except Exception:
                continue  # values the encoder itself refuses never reach the wire
            h.send_raw(frame)
            sent += 1
        h.run(0.5, decode=False)
    assert sent > 1500
    counters = h.sim.counters()[1]
    assert counters["internal_errors"] == 0
    assert counters["messages_in"] >= sent * 0.9
    h.run(3.0, decode=False)  # let any fuzzed reboot finish
    # The fuzz may legitimately have stopped streams: restore HEARTBEAT the normal way.
    h.send(h.command_long(MAV.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 0))
    h.run(2.0)
    assert h.acks(MAV.MAV_CMD_SET_MESSAGE_INTERVAL) == [MAV.MAV_RESULT_ACCEPTED]
    assert h.messages("HEARTBEAT"), "the vehicle stopped streaming"
    assert np.all(np.isfinite(h.truth().pos_enu_m))
