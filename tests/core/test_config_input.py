"""Bad config input is refused by name (yaml_strict, connection_strings, the links' checks)."""

from __future__ import annotations

from pathlib import Path

import pytest

from companion import connection_strings as cs
from companion.config import ConfigError, load_config, parse_config


def _load(tmp_path: Path, text: str | bytes) -> object:
    p = tmp_path / "c.yaml"
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text, encoding="utf-8")
    return load_config(p)


@pytest.mark.parametrize(
    ("text", "wanted"),
    [
        ("vehicle:\n  airspeed_m_s: 20\n  airspeed_m_s: 25\n", "duplicate key 'airspeed_m_s'"),
        ("link: {}\nlink: {autopilot_compid: 5}\n", "duplicate key 'link' (first given on line 1)"),
        ("vehicle:\n  ? [a, b]\n  : 1\n", "a key must be a name or a number, got ['a', 'b']"),
    ],
)
def test_a_key_given_twice_or_unhashable_is_refused_with_its_line(
    tmp_path: Path, text: str, wanted: str
) -> None:
    with pytest.raises(ConfigError) as exc:
        _load(tmp_path, text)
    msg = str(exc.value)
    assert wanted in msg and "c.yaml" in msg and "line" in msg


def test_an_exponent_without_a_point_is_a_number(tmp_path: Path) -> None:
    """YAML 1.1 reads ``1e-3`` as a string; the config reads it as the number it is."""
    cfg = _load(tmp_path, "guidance:\n  tstar_tol_s: 1e-3\n  radius: 2E+2\n")
    assert cfg.guidance.tstar_tol_s == 0.001  # type: ignore[attr-defined]
    assert cfg.guidance.radius == 200.0  # type: ignore[attr-defined]


def test_a_merge_key_merges_and_may_be_overridden_once(tmp_path: Path) -> None:
    base = "link:\n  <<: {autopilot_compid: 5, heartbeat_timeout_s: 4}\n  autopilot_compid: 6\n"
    cfg = _load(tmp_path, base)
    assert (cfg.link.autopilot_compid, cfg.link.heartbeat_timeout_s) == (6, 4.0)  # type: ignore[attr-defined]
    with pytest.raises(ConfigError, match="duplicate key 'autopilot_compid'"):
        _load(tmp_path, base + "  autopilot_compid: 7\n")


def test_a_file_that_is_not_utf8_is_refused_with_the_byte(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"c\.yaml: not UTF-8 text: byte 0xff at offset 9"):
        _load(tmp_path, b"vehicle: \xff\n")


def test_an_origin_needs_its_latitude_and_longitude() -> None:
    with pytest.raises(ConfigError) as exc:
        parse_config({"origin": {"lat_deg": 47.4}})
    assert "origin.lon_deg is missing" in str(exc.value) and "47.4" in str(exc.value)
    with pytest.raises(ConfigError, match=r"origin\.lat_deg is missing"):
        parse_config({"origin": {}})
    assert parse_config({"origin": None}).origin is None  # null: HOME_POSITION's, as absent
    o = parse_config({"origin": {"lat_deg": 47.4, "lon_deg": 8.5}}).origin
    assert o is not None and (o.lat_deg, o.lon_deg, o.alt_m) == (47.4, 8.5, 0.0)


GOOD = [
    "udpin:127.0.0.1:14550",
    "udp:0.0.0.0:14550",
    "udpout:192.168.1.10:14550",
    "udpbcast:192.168.1.255:14550",
    "tcp:127.0.0.1:5760",
    "tcpin:0.0.0.0:5760",
    "/dev/ttyAMA0,921600",
    "/dev/serial/by-id/usb-ArduPilot_fmuv3-if00",
    "COM3,57600",
    "com4",
    "udpin::14550",  # every interface
    "127.0.0.1:14551",  # a bare HOST:PORT: pymavlink listens on it
    "mcast:",
    "uds:/run/autopilot.sock",
]
BAD = [
    ("udpin:127.0.0.1:99999", "port '99999' is not a number in [1, 65535]"),
    ("udpin:127.0.0.1:abc", "port 'abc'"),
    ("udpin:127.0.0.1:-1", "port '-1'"),
    ("udpin:127.0.0.1", "is not udpin:HOST:PORT"),
    ("udpin:[::1]:14550", "no IPv6"),
    ("udpin:127.0.0.1:14550:1", "is not udpin:HOST:PORT"),
    ("/dev/serial/by-path/pci-0000:00:14.0-usb-0:2:1.0-port0", "opens as UDP"),
    ("/var/log/flight.tlog", "names a log file"),
    ("uds:", "has no socket path"),
    ("garbage", "is neither a network address nor a serial device"),
    ("/dev/ttyAMA0,fast", "baud 'fast'"),
    ("/dev/ttyAMA0,0", "baud '0'"),
]


@pytest.mark.parametrize("value", GOOD)
def test_the_connection_forms_pymavlink_opens_are_accepted(value: str) -> None:
    assert parse_config({"link": {"autopilot": value}}).link.autopilot == value
    cfg = parse_config({"link": {"autopilot": "udpin:127.0.0.1:14999"}, "target": {"link": value}})
    assert cfg.target.link == value


@pytest.mark.parametrize(("value", "wanted"), BAD)
def test_a_connection_string_that_can_never_open_is_refused(value: str, wanted: str) -> None:
    for section, key in (("link", "autopilot"), ("target", "link")):
        with pytest.raises(ConfigError) as exc:
            parse_config({section: {key: value}})
        msg = str(exc.value)
        assert f"{section}.{key} = {value!r}" in msg and wanted in msg and cs.FORMS in msg


@pytest.mark.parametrize(
    ("autopilot", "target", "why"),
    [
        ("udpin:127.0.0.1:14620", "udpin:127.0.0.1:14620", "the same address"),
        ("udpin:127.0.0.1:14620", "udp:0.0.0.0:14620", "both listen on udp port 14620"),
        ("tcpin:0.0.0.0:5760", "tcpin:127.0.0.1:5760", "both listen on tcp port 5760"),
        ("/dev/ttyS0,57600", "/dev/ttyS0,921600", "the same device or socket"),
        ("udpout:10.0.0.2:14550", "udpout:10.0.0.2:14550", "the same address"),
        ("udpin:127.0.0.1:14620", "udpout:127.0.0.1:14620", "sends to the other's own listening"),
        ("udpin::14620", "udpout:localhost:14620", "sends to the other's own listening"),
    ],
)
def test_two_links_that_collide_are_refused(autopilot: str, target: str, why: str) -> None:
    with pytest.raises(ConfigError) as exc:
        parse_config({"link": {"autopilot": autopilot}, "target": {"link": target}})
    assert why in str(exc.value) and repr(target) in str(exc.value)


@pytest.mark.parametrize(
    ("autopilot", "target"),
    [
        ("udpin:127.0.0.1:14620", "udpin:127.0.0.1:14621"),
        ("udpin:127.0.0.1:14620", "tcpin:127.0.0.1:14620"),  # udp and tcp ports differ
        ("udpin:127.0.0.1:14620", "udpin:127.0.0.2:14620"),
        ("udpin:127.0.0.1:14620", "udpout:10.0.0.7:14620"),  # one listens, one sends away
        ("/dev/ttyS0,57600", "/dev/ttyS1,57600"),
    ],
)
def test_two_links_that_do_not_collide_are_accepted(autopilot: str, target: str) -> None:
    cfg = parse_config({"link": {"autopilot": autopilot}, "target": {"link": target}})
    assert (cfg.link.autopilot, cfg.target.link) == (autopilot, target)


def test_a_regular_file_is_not_a_serial_device(tmp_path: Path) -> None:
    """pymavlink replays a file (runs one under /bin/): never a link."""
    f = tmp_path / "not_a_tty"
    f.write_text("x")
    with pytest.raises(ConfigError, match="is a regular file, which pymavlink would replay"):
        parse_config({"link": {"autopilot": f"{f},57600"}})


def test_the_target_may_not_claim_the_autopilot_s_ids() -> None:
    with pytest.raises(ConfigError) as exc:
        parse_config({"link": {"autopilot_sysid": 2}})  # the target's default sysid
    assert "target.sysid = 2 is the autopilot's" in str(exc.value)
    with pytest.raises(ConfigError, match=r"target\.sysid = 7"):
        parse_config(
            {
                "link": {"autopilot_sysid": 7, "autopilot_compid": 1},
                "target": {"sysid": 7, "compid": 1},
            }
        )
    # another component of the same system is a different sender
    cfg = parse_config({"link": {"autopilot_sysid": 7}, "target": {"sysid": 7, "compid": 158}})
    assert (cfg.link.autopilot_sysid, cfg.target.compid) == (7, 158)
    assert parse_config({"link": {"autopilot_sysid": 1}}).target.sysid == 2
