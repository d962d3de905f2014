"""Flight-mode decoding of HEARTBEAT.custom_mode per autopilot profile.

ArduPlane puts its mode number in custom_mode (ArduPlane/mode.h ``Mode::Number``). PX4 packs
``px4_custom_mode``: main mode in bits 16-23, sub mode in bits 24-31 (px4_custom_mode.h).
"""

from __future__ import annotations

from dataclasses import dataclass

MAV_MODE_FLAG_SAFETY_ARMED = 128

ARDUPLANE_MODES: dict[int, str] = {
    0: "MANUAL",
    1: "CIRCLE",
    2: "STABILIZE",
    3: "TRAINING",
    4: "ACRO",
    5: "FBWA",
    6: "FBWB",
    7: "CRUISE",
    8: "AUTOTUNE",
    10: "AUTO",
    11: "RTL",
    12: "LOITER",
    13: "TAKEOFF",
    14: "AVOID_ADSB",
    15: "GUIDED",
    16: "INITIALISING",
    17: "QSTABILIZE",
    18: "QHOVER",
    19: "QLOITER",
    20: "QLAND",
    21: "QRTL",
    22: "QAUTOTUNE",
    23: "QACRO",
    24: "THERMAL",
    25: "LOITER_ALT_QLAND",
}
ARDUPLANE_NUMBERS = {name: num for num, name in ARDUPLANE_MODES.items()}

PX4_MAIN_MODES: dict[int, str] = {
    1: "MANUAL",
    2: "ALTCTL",
    3: "POSCTL",
    4: "AUTO",
    5: "ACRO",
    6: "OFFBOARD",
    7: "STABILIZED",
    8: "RATTITUDE",
    9: "SIMPLE",
    10: "TERMINATION",
}
PX4_MAIN_AUTO = 4
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_POSCTL = 3
# AUTO sub modes; LOITER is what ground stations call HOLD.
PX4_AUTO_SUB_MODES: dict[int, str] = {
    1: "READY",
    2: "TAKEOFF",
    3: "HOLD",
    4: "MISSION",
    5: "RTL",
    6: "LAND",
    8: "FOLLOW_TARGET",
    9: "PRECLAND",
    10: "VTOL_TAKEOFF",
}
PX4_POSCTL_SUB_MODES: dict[int, str] = {0: "POSCTL", 1: "ORBIT"}


def px4_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """Pack PX4's (main, sub) mode into HEARTBEAT.custom_mode."""
    return ((main_mode & 0xFF) << 16) | ((sub_mode & 0xFF) << 24)


def mode_name(profile: str, custom_mode: int) -> str:
    """The profile's name for ``custom_mode``: "GUIDED", "OFFBOARD", "HOLD", ... or "UNKNOWN(n)"."""
    if profile == "ardupilot":
        return ARDUPLANE_MODES.get(custom_mode, f"UNKNOWN({custom_mode})")
    if profile == "px4":
        main = (custom_mode >> 16) & 0xFF
        sub = (custom_mode >> 24) & 0xFF
        if main == PX4_MAIN_AUTO:
            return PX4_AUTO_SUB_MODES.get(sub, f"AUTO.UNKNOWN({sub})")
        if main == PX4_MAIN_POSCTL:
            return PX4_POSCTL_SUB_MODES.get(sub, "POSCTL")
        return PX4_MAIN_MODES.get(main, f"UNKNOWN({custom_mode})")
    raise ValueError(f"profile must be 'ardupilot' or 'px4', got {profile!r}")


def engage_mode(profile: str, style: str) -> str:
    """The mode in which the daemon may command (docs/design.md "How the autopilots take commands").

    ArduPlane takes every style only in GUIDED. PX4 takes setpoint streams only in OFFBOARD; its
    own orbit (DO_ORBIT, the autopilot-loiter baseline) is flown in HOLD.
    """
    if profile == "ardupilot":
        return "GUIDED"
    if profile == "px4":
        return "HOLD" if style == "autopilot-loiter" else "OFFBOARD"
    raise ValueError(f"profile must be 'ardupilot' or 'px4', got {profile!r}")


@dataclass(frozen=True)
class DecodedHeartbeat:
    armed: bool
    mode: str


def decode_heartbeat(profile: str, base_mode: int, custom_mode: int) -> DecodedHeartbeat:
    """Armed flag from base_mode, mode name from custom_mode."""
    return DecodedHeartbeat(
        armed=bool(base_mode & MAV_MODE_FLAG_SAFETY_ARMED), mode=mode_name(profile, custom_mode)
    )
