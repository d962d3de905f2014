"""The pymavlink connection strings the daemon opens (``link.autopilot``, ``target.link``).

Checked when the config loads: the daemon retries a link that fails to open (a serial device
not yet plugged in, a peer not yet up), so a string that can never open would be retried for
ever, its error logged once. The forms are those ``pymavlink.mavutil.mavlink_connection``
opens as a live link (pymavlink 2.4): ``udpin:HOST:PORT`` (``udp:`` and a bare ``HOST:PORT``
the same; an empty HOST is every interface), ``udpout:HOST:PORT``, ``udpbcast:HOST:PORT``,
``tcp:HOST:PORT``, ``tcpin:HOST:PORT``, ``mcast:[...]``, ``uds:PATH`` / ``unix:PATH``, and a
serial device ``/dev/...`` or ``COMn`` with an optional ``,BAUD``. Its UDP and TCP split
``HOST:PORT`` at every ``:``, so an IPv6 address never opens; a device path with a ``:`` (some
``/dev/serial/by-path`` names) is taken for UDP. A log (``.tlog`` ...) or a program would be
replayed or run: not a link.
"""

from __future__ import annotations

import re
from typing import NamedTuple

NETWORK_SCHEMES = ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin")
OTHER_SCHEMES = ("mcast", "uds", "unix")
LISTENING = {"udpin": "udp", "udp": "udp", "tcpin": "tcp"}
SENDING = {"udpout": "udp", "udpbcast": "udp", "tcp": "tcp"}
LOCAL_HOSTS = ("", "0.0.0.0", "127.0.0.1", "localhost")
FORMS = (
    "udpin:/udp:/udpout:/udpbcast:/tcp:/tcpin:HOST:PORT (HOST without ':'), mcast:, "
    "uds:PATH, or a serial /dev/DEVICE[,BAUD] or COMn[,BAUD]"
)
_BAUD_MAX = 20_000_000


class Endpoint(NamedTuple):
    """What a connection string opens: ``scheme`` with a (host, port), or "serial" with the
    device, or "other" (mcast, uds) with the rest of the string."""

    scheme: str
    host: str
    port: int
    device: str


def _host_port(scheme: str, rest: str) -> Endpoint:
    parts = rest.split(":")
    if len(parts) != 2:
        raise ValueError(
            f"is not {scheme}:HOST:PORT (pymavlink splits it at every ':', so HOST may hold "
            f"none: no IPv6)"
        )
    host, port_text = parts
    if not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
        raise ValueError(f"port {port_text!r} is not a number in [1, 65535]")
    return Endpoint(scheme, host, int(port_text), "")


def parse(value: str) -> Endpoint:
    """The endpoint of ``value``; ``ValueError`` saying what is wrong with it."""
    scheme, sep, rest = value.partition(":")
    if sep and scheme in NETWORK_SCHEMES:
        return _host_port(scheme, rest)
    if sep and scheme in OTHER_SCHEMES:
        if scheme != "mcast" and not rest:
            raise ValueError(f"has no socket path after {scheme}:")
        return Endpoint("other", "", 0, value)
    device, comma, baud = value.partition(",")
    if comma and not (baud.isdigit() and 1 <= int(baud) <= _BAUD_MAX):
        raise ValueError(f"baud {baud!r} is not a number in [1, {_BAUD_MAX}]")
    if device.startswith("/"):
        if ":" in device:
            raise ValueError(
                "is a device path with a ':', which pymavlink opens as UDP: use its "
                "/dev/serial/by-id/ name or the /dev/tty* it links to"
            )
        if device.rsplit(".", 1)[-1].lower() in ("tlog", "log", "mavlink", "raw", "bin"):
            raise ValueError("names a log file, which pymavlink would replay: not a link")
        return Endpoint("serial", "", 0, device)
    if re.fullmatch(r"com[0-9]+", device, re.IGNORECASE):
        return Endpoint("serial", "", 0, device.upper())
    if sep and not comma:
        return _host_port("udp", value)  # a bare HOST:PORT: pymavlink listens on it
    raise ValueError("is neither a network address nor a serial device")


def _same_host(a: str, b: str) -> bool:
    return a == b or a in ("", "0.0.0.0") or b in ("", "0.0.0.0")


def conflict(a: Endpoint, b: Endpoint) -> str | None:
    """Why two links cannot both be opened as configured, or None: one serial device twice,
    one address twice, two sockets listening on one port (the kernel hands each datagram to
    one of them only), or one sending into the other's listening socket."""
    if "serial" in (a.scheme, b.scheme) or "other" in (a.scheme, b.scheme):
        same = a.scheme == b.scheme and a.device == b.device
        return "they open the same device or socket" if same else None
    if (a.scheme, a.host, a.port) == (b.scheme, b.host, b.port):
        return "they are the same address"
    la, lb = LISTENING.get(a.scheme), LISTENING.get(b.scheme)
    if la is not None and la == lb and a.port == b.port and _same_host(a.host, b.host):
        return f"both listen on {la} port {a.port}"
    for listen, send in ((a, b), (b, a)):
        kind = LISTENING.get(listen.scheme)
        if (
            kind is not None
            and kind == SENDING.get(send.scheme)
            and send.port == listen.port
            and send.host in LOCAL_HOSTS
            and listen.host in (*LOCAL_HOSTS, send.host)
        ):
            return f"one sends to the other's own listening {kind} port {listen.port}"
    return None
