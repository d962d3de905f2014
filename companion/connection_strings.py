"""The pymavlink connection strings the daemon opens (``link.autopilot``, ``target.link``).

Checked when the config loads: the daemon retries a link that fails to open (a serial device
not yet plugged in, a peer not yet up), so a string that can never open would be retried for
ever, its error logged once. Forms, as ``pymavlink.mavutil.mavlink_connection`` reads them:
``udpin:HOST:PORT`` (``udp:`` the same), ``udpout:HOST:PORT``, ``udpbcast:HOST:PORT``,
``tcp:HOST:PORT``, ``tcpin:HOST:PORT``, and a serial device ``/dev/...`` or ``COMn``, with an
optional ``,BAUD``.
"""

from __future__ import annotations

import re
from typing import NamedTuple

NETWORK_SCHEMES = ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin")
LISTENING_SCHEMES = {"udpin": "udp", "udp": "udp", "tcpin": "tcp"}
FORMS = "udpin:/udpout:/udpbcast:/tcp:/tcpin:HOST:PORT, or a serial /dev/DEVICE[,BAUD] or COMn"
_BAUD_MAX = 20_000_000


class Endpoint(NamedTuple):
    """What a connection string opens: ``kind`` "udp"/"tcp" with a (host, port) it listens
    on or sends to, or "serial" with the device."""

    scheme: str
    host: str
    port: int
    device: str


def parse(value: str) -> Endpoint:
    """The endpoint of ``value``; ``ValueError`` saying what is wrong with it."""
    scheme, sep, rest = value.partition(":")
    if sep and scheme in NETWORK_SCHEMES:
        host, sep2, port_text = rest.rpartition(":")
        if not sep2 or not host:
            raise ValueError(f"has no HOST:PORT after {scheme}:")
        if not port_text.isdigit() or not 1 <= int(port_text) <= 65535:
            raise ValueError(f"port {port_text!r} is not a number in [1, 65535]")
        return Endpoint(scheme, host, int(port_text), "")
    device, comma, baud = value.partition(",")
    if not (device.startswith("/") or re.fullmatch(r"COM[0-9]+", device)):
        raise ValueError("is neither a network address nor a serial device")
    if comma and not (baud.isdigit() and 1 <= int(baud) <= _BAUD_MAX):
        raise ValueError(f"baud {baud!r} is not a number in [1, {_BAUD_MAX}]")
    return Endpoint("serial", "", 0, device)


def conflict(a: Endpoint, b: Endpoint) -> str | None:
    """Why two links cannot both be opened as configured, or None: one serial device twice,
    one address twice, or two sockets listening on one port (the kernel hands each datagram to
    one of them only)."""
    if a.scheme == "serial" or b.scheme == "serial":
        return "they open the same serial device" if a.device and a.device == b.device else None
    if (a.scheme, a.host, a.port) == (b.scheme, b.host, b.port):
        return "they are the same address"
    la, lb = LISTENING_SCHEMES.get(a.scheme), LISTENING_SCHEMES.get(b.scheme)
    wildcard = ("0.0.0.0", "::", "")
    hosts_overlap = a.host == b.host or a.host in wildcard or b.host in wildcard
    if la is not None and la == lb and a.port == b.port and hosts_overlap:
        return f"both listen on {la} port {a.port}"
    return None
