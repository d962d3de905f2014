"""Fuzzing the daemon's receive path, the short run (issue 11 "Hostile input").

Bytes -> pymavlink (robust parsing) -> LinkDecoder -> core -> encoder -> guard, in-process
(tests/link/fuzz_rig.py). Per input: nothing escapes ``Daemon.iterate``, the parser never
raises into ``recv_all``, nothing non-finite reaches the estimator, the core's vehicle state or
a sent message, and every message sent is in the allow-list. The long run (>= 10^6 inputs) is
bench/bench_fuzz.py; the regression corpus is tests/link/data/fuzz_corpus/ (README there).
"""

from __future__ import annotations

import math
import random
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.core_types import TargetSample

from .fuzz_rig import (
    AUTOPILOT,
    CONFIGS,
    TARGET,
    ReceiveRig,
    _finite_fields,
    base_corpus,
    mutate,
    reframe,
    regression_corpus,
)

CORPUS = base_corpus()
REGRESSION = regression_corpus()
_DECODED = (0, 2, 30, 31, 33, 74, 144, 242)


@pytest.fixture(scope="module")
def rigs() -> dict[str, ReceiveRig]:
    """Both profiles and both target sources (the hypothesis test samples every config)."""
    names = (
        "ardupilot_hale_time_optimal_rates.yaml",
        "px4_hale_path.yaml",
        "px4_male_lyapunov3d.yaml",
    )
    return {name: ReceiveRig(name) for name in names}


def test_the_regression_corpus_is_there() -> None:
    names = {n for n, _ in REGRESSION}
    assert "issue11_zero_length_v2_truncated.bin" in names
    assert len(REGRESSION) >= 30
    assert all(len(b) <= 1024 for _, b in REGRESSION)


@pytest.mark.parametrize(("name", "frame"), REGRESSION, ids=[n for n, _ in REGRESSION])
def test_regression_frame_keeps_the_invariants(
    rigs: dict[str, ReceiveRig], name: str, frame: bytes
) -> None:
    for rig in rigs.values():
        before = rig.bad()
        rig.fuzz([frame])
        rig.fuzz([frame[: len(frame) // 2], frame[len(frame) // 2 :]])  # split across reads
        # A healthy stream afterwards: the daemon is back to work (a mode or stamp attack may
        # disengage it; the next genuine heartbeat and samples engage it again).
        rig.run_clean(1.0, dt_s=0.02)
        assert rig.bad() == before, (rig.config_name, rig.findings)
        assert rig.daemon.state.value == "TRACKING", (rig.config_name, rig.daemon.state)


def test_the_corpus_reaches_the_decoder() -> None:
    """The CRC-correct hostile frames are decoded and refused for a counted reason (not just
    dropped at the CRC): the fuzz exercises validation, not only framing. Its own rig: the
    module's is shared with whichever tests an xdist worker ran before (none, run alone)."""
    rig = ReceiveRig(CONFIGS[0])
    rig.run_clean(1.0, dt_s=0.02)  # engaged, as the regression tests leave it
    for _, frame in REGRESSION:
        rig.fuzz([frame])
        rig.run_clean(1.0, dt_s=0.02)
    rejected = rig.daemon.decoder.rejected
    for reason in ("nonfinite_vfr_hud", "target_nonfinite", "bad_home_position"):
        assert rejected[reason] > 0, dict(rejected)


_frames = st.one_of(
    st.binary(max_size=300),  # random bytes
    st.builds(  # a CRC-correct frame of a decoded type with an arbitrary payload
        lambda mid, p, ids, sig: reframe(
            mid,
            p,
            sysid=ids[0],
            compid=ids[1],
            incompat=1 if sig else 0,
            signature=bytes(13) if sig else b"",
        ),
        st.sampled_from(_DECODED),
        st.binary(max_size=64),
        st.sampled_from((AUTOPILOT, TARGET, (42, 1))),
        st.booleans(),
    ),
    st.builds(  # the bench's mutations of real and generated frames
        lambda i, seed: mutate(CORPUS[i], random.Random(seed), CORPUS)[0],
        st.integers(0, len(CORPUS) - 1),
        st.integers(0, 2**32 - 1),
    ),
)


@settings(
    max_examples=25,
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(config=st.sampled_from(CONFIGS), frames=st.lists(_frames, min_size=1, max_size=12))
def test_fuzzed_frames_keep_the_invariants(config: str, frames: list[bytes]) -> None:
    rig = ReceiveRig(config, warmup_s=3.0)
    rig.fuzz(frames)
    rig.run_clean(0.5, dt_s=0.02)
    assert rig.bad() == dict.fromkeys(rig.bad(), 0), rig.findings
    assert rig.counts["sent"] > 0  # it kept talking: heartbeats, setpoints


def test_a_target_faster_than_any_vehicle_is_refused_with_a_reason() -> None:
    """Found by bench/bench_fuzz.py: FOLLOW_TARGET vel = 3.4e38 m/s (finite) twice made the
    estimator's candidate track solve a singular matrix, out of the daemon loop
    (crash_follow_target_vel_max_float.bin). Refused in the decoder, counted."""
    from companion.geometry.geodesy import LocalFrame
    from companion.link.decode import LinkDecoder
    from companion.link.identity import AutopilotPin, TargetFilter

    from .helpers import wire

    dec = LinkDecoder(
        profile="px4", style="path", pin=AutopilotPin(1), target=TargetFilter(2),
        target_source="follow_target", frame=LocalFrame(47.0, 8.0, 500.0),
        default_airspeed_m_s=20.0,
    )  # fmt: skip
    for i in range(3):
        dec.handle(wire(mav2.MAVLink_attitude_message(1000 + 20 * i, 0, 0, 0, 0, 0, 0)), 0.02 * i)
    assert dec.clock.started

    def follow(alt_m: float, vel: list[float]) -> Any:
        return wire(
            mav2.MAVLink_follow_target_message(
                0, 3, 470020000, 80000000, alt_m, vel, [0.0] * 3, [1.0, 0, 0, 0], [0.0] * 3,
                [0.0] * 3, 0,
            ),
            sysid=2,
        )  # fmt: skip

    assert dec.handle(follow(500.0, [12.0, -3.0, 0.5]), 0.1)  # a real one passes
    for alt_m, vel in [(500.0, [3.4e38, 0, 0]), (500.0, [0, 0, -1001.0]), (1e7, [0, 0, 0])]:
        assert dec.handle(follow(alt_m, vel), 0.1) == []
    assert dec.rejected["target_implausible"] == 3


# -- the rig's checks can fail ---------------------------------------------------------------


def test_rig_counts_a_non_finite_estimator_input() -> None:
    rig = ReceiveRig(CONFIGS[0], warmup_s=1.0)
    t = rig.daemon.decoder.clock.now(rig.mono_s)
    rig.daemon._dispatch([TargetSample(t, np.array([math.nan, 0.0, 0.0]), None)], rig.mono_s)
    assert rig.counts["nonfinite_estimator"] == 1


def test_rig_counts_an_escape_and_a_parser_failure(monkeypatch: pytest.MonkeyPatch) -> None:
    rig = ReceiveRig(CONFIGS[0], warmup_s=1.0)

    def boom(*_: Any) -> None:
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(rig.daemon, "_maybe_step", boom)
    rig.fuzz([b"\x00"])
    assert rig.counts["escapes"] >= 1
    monkeypatch.setattr(rig.conn.conn.mav, "parse_char", boom)
    rig.fuzz([b"\x00"])
    assert rig.counts["parser_failures"] >= 1


def test_rig_finds_non_finite_fields_but_allows_do_orbit_defaults() -> None:
    sat = mav2.MAVLink_set_attitude_target_message(0, 1, 1, 0xC6, [1.0, 0, 0, math.nan], 0, 0, 0, 0)
    assert _finite_fields(sat) == ["q"]
    orbit = mav2.MAVLink_command_int_message(
        1, 1, 0, 34, 0, 0, 80.0, math.nan, math.nan, 0.0, 1, 1, 100.0
    )
    assert _finite_fields(orbit) == []
    repo = mav2.MAVLink_command_int_message(1, 1, 0, 192, 0, 0, -1.0, 0.0, math.inf, 0, 1, 1, 1.0)
    assert _finite_fields(repo) == ["param3"]
