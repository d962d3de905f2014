"""MAVLink 2 signing (issue 11): the key file, the timestamp store, the guarded signature check.

The rules are the MAVLink signing specification's (mavlink.io, guide/message_signing): a
32-byte secret, SHA-256 over key + frame + link id + timestamp truncated to 48 bits, a 48-bit
timestamp in 10 us units since 2015-01-01 that increases on every frame of a (link id, sysid,
compid) stream, a new stream accepted only within one minute of our own timestamp, the own
timestamp persisted at least once a minute and restarted at max(stored, clock).

pymavlink's ``MAVLink.check_signature`` stores a stream's timestamp *before* it compares the
signature, so one forged frame carrying a huge timestamp makes every later genuine frame of
that stream "old": a lock-out by anyone who can inject bytes. :class:`SignatureGuard` replaces
it on the MAVLink instance with the order of the C library's ``mavlink_signature_check``
(mavlink_helpers.h): the signature first, only then the stream's timestamp, and only a
verified frame moves anything. It also keeps the stream table itself, so a reopened
transport (a new pymavlink object) does not forget which timestamps were already seen.

The key never appears in an exception, a log line or ``repr``; errors name the config key and
the file's path, never its content.
"""

from __future__ import annotations

import contextlib
import hashlib
import hmac
import logging
import os
import stat
import struct
from collections import Counter
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

_log = logging.getLogger(__name__)

EPOCH_2015_S = 1_420_070_400  # 2015-01-01T00:00:00Z in Unix seconds (the spec's epoch)
TICKS_PER_S = 100_000  # the signing timestamp counts 10 us ticks
TIMESTAMP_MAX = 2**48 - 1  # 48 bits on the wire
# A new stream older than our timestamp by more than this is refused (the spec; pymavlink and
# mavlink_signature_check: 6000 * 1000 ticks).
NEW_STREAM_WINDOW = 60 * TICKS_PER_S
# Restart at the stored timestamp plus one minute (GCS_MAVLINK::load_signing_key does the same
# with its 30 s saves): more than what one save period can have used.
RESTORE_MARGIN = 60 * TICKS_PER_S
SAVE_PERIOD_S = 30.0  # GCS_MAVLINK::save_signing_timestamp saves every 30 s; the spec: <= 60 s
# A verified frame moves our timestamp up to its own (the spec, mavlink_signature_check), but
# not beyond our clock plus this: a peer with a broken clock (a GPS week roll-over) must not
# push ours towards the 48-bit end, where it would wrap and every frame we sign would be old.
# A month still lets a companion whose clock is days behind catch up with the autopilot's.
FOLLOW_AHEAD_MAX = 30 * 86_400 * TICKS_PER_S
# Accepted unsigned or badly signed, as ArduPilot's accept_unsigned_callback does
# (GCS_Signing.cpp: RADIO_STATUS, RADIO): a radio modem injects them and cannot sign.
UNSIGNED_ALLOWED_IDS = frozenset({109, 166})

KEY_LEN = 32
CREDENTIAL_PREFIX = "credential:"
STATE_FILE_NAME = "mavlink-signing-timestamp"
_READ_MAX = 256  # bytes read from the key or state file at most


class SigningError(ValueError):
    """A refused signing setup; the text names the config key and the path, never the key."""


def clock_timestamp(wall_s: float) -> int:
    """The signing timestamp of a wall-clock time (Unix seconds), clipped at the 2015 epoch."""
    return max(0, int((wall_s - EPOCH_2015_S) * TICKS_PER_S))


def _expand(value: str, key: str, env: Mapping[str, str]) -> Path:
    """``credential:NAME`` and a leading ``$CREDENTIALS_DIRECTORY`` / ``$STATE_DIRECTORY`` (the
    directories systemd hands a service for LoadCredential= and StateDirectory=)."""
    given = value  # what the config says, for the messages
    if value.startswith(CREDENTIAL_PREFIX):
        name = value[len(CREDENTIAL_PREFIX) :]
        if not name or "/" in name:
            raise SigningError(f"{key} = {value!r}: a credential name without '/' is needed")
        value = "$CREDENTIALS_DIRECTORY/" + name
    for var in ("CREDENTIALS_DIRECTORY", "STATE_DIRECTORY"):
        for form in (f"${var}", f"${{{var}}}"):
            if value == form or value.startswith(form + "/"):
                base = env.get(var)
                if not base:
                    raise SigningError(
                        f"{key} = {given!r} needs ${var}, which is not set (systemd sets it "
                        f"for {'LoadCredential=' if var.startswith('CRED') else 'StateDirectory='})"
                    )
                return Path(base) / value[len(form) :].lstrip("/")
    return Path(value)


def key_path(value: str, env: Mapping[str, str], key: str = "link.signing_key_file") -> Path:
    """Where the key file is (see :func:`_expand`)."""
    return _expand(value, key, env)


def load_key(
    value: str, env: Mapping[str, str] | None = None, key: str = "link.signing_key_file"
) -> bytes:
    """The 32-byte secret from a file holding exactly 32 raw bytes, or 64 hex characters
    (surrounding whitespace ignored), as MAVProxy's ``signing setup`` prints SHA-256(passphrase).

    An all-zero key is refused (a SETUP_SIGNING of zeros disables signing in ArduPilot,
    GCS_MAVLINK::load_signing_key). A file readable by group or others is a warning: systemd's
    LoadCredential= hands the service a 0400 copy, so only a hand-placed file can be loose.
    """
    env = os.environ if env is None else env
    path = key_path(value, env, key)
    try:
        with path.open("rb") as f:  # bounded: a device path (/dev/zero) must not hang the start
            data = f.read(_READ_MAX)
            mode = os.fstat(f.fileno()).st_mode
    except OSError as exc:
        raise SigningError(f"{key}: cannot read the key file {path}: {exc.strerror}") from None
    if len(data) == KEY_LEN:
        secret = data
    else:
        text = data.strip()
        try:
            secret = bytes.fromhex(text.decode("ascii")) if len(text) == 2 * KEY_LEN else b""
        except (UnicodeDecodeError, ValueError):
            secret = b""
        if len(secret) != KEY_LEN:
            raise SigningError(
                f"{key}: the key file {path} ({len(data)} bytes) must hold exactly 32 raw bytes "
                f"or 64 hex characters"
            )
    if not any(secret):
        raise SigningError(f"{key}: the key file {path} holds an all-zero key (that disables "
                           f"signing in ArduPilot): create a random one")  # fmt: skip
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        _log.warning(
            "%s: the key file %s is accessible to group or others (mode %04o): chmod 0400, or "
            "use systemd LoadCredential=",
            key,
            path,
            stat.S_IMODE(mode),
        )
    return secret


def state_path(value: str | None, env: Mapping[str, str] | None = None) -> Path:
    """The timestamp file: ``link.signing_state_file``, or null = ``$STATE_DIRECTORY/`` +
    :data:`STATE_FILE_NAME` (systemd's StateDirectory=companion: /var/lib/companion)."""
    env = os.environ if env is None else env
    key = "link.signing_state_file"
    if value is not None:
        return _expand(value, key, env)
    base = env.get("STATE_DIRECTORY")
    if not base:
        raise SigningError(
            f"{key} = null needs $STATE_DIRECTORY (systemd StateDirectory=), which is not set: "
            f"give the timestamp file's path"
        )
    # StateDirectory= with several entries sets a colon-separated list: the first is ours.
    return Path(base.split(":")[0]) / STATE_FILE_NAME


def checked_state_path(value: str | None, env: Mapping[str, str] | None = None) -> Path:
    """:func:`state_path`, refused when it names a directory: the timestamp could never be
    saved there, and a restart would reuse timestamps (replays)."""
    path = state_path(value, env)
    if path.is_dir():
        raise SigningError(
            f"link.signing_state_file = {value!r}: {path} is a directory; give the timestamp "
            f"file's path (e.g. {path / STATE_FILE_NAME})"
        )
    return path


class TimestampStore:
    """The signing timestamp on disk: one decimal integer and a newline, replaced atomically
    (temporary file in the same directory, fsync, rename), so a crash leaves the old or the new
    value, never a torn one."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.saves = 0

    def load(self) -> int | None:
        """The stored timestamp, or None (with a warning) when missing or unreadable."""
        try:
            with self.path.open("rb") as f:
                text = f.read(_READ_MAX).decode("ascii")
        except FileNotFoundError:
            _log.warning("signing timestamp file %s is missing: starting from the clock", self.path)
            return None
        except (OSError, UnicodeDecodeError) as exc:
            _log.warning(
                "signing timestamp file %s is unreadable (%s): starting from the clock",
                self.path,
                exc,
            )
            return None
        s = text.strip()
        if not s.isdigit() or int(s) > TIMESTAMP_MAX:
            _log.warning(
                "signing timestamp file %s is corrupt (%d bytes): starting from the clock",
                self.path,
                len(text),
            )
            return None
        return int(s)

    def save(self, timestamp: int) -> bool:
        """Write ``timestamp``; False (logged) when the directory is not writable."""
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            try:
                os.write(fd, f"{int(timestamp)}\n".encode("ascii"))
                os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(tmp, self.path)
            with contextlib.suppress(OSError):  # the rename itself on disk (not on every FS)
                dfd = os.open(self.path.parent, os.O_RDONLY)
                try:
                    os.fsync(dfd)
                finally:
                    os.close(dfd)
        except OSError as exc:
            _log.warning("cannot save the signing timestamp to %s: %s", self.path, exc)
            return False
        self.saves += 1
        return True


def start_timestamp(stored: int | None, now_ts: int) -> int:
    """max(stored + one minute, clock) (the spec's start rule, with load_signing_key's margin)."""
    if stored is None:
        return now_ts
    return min(TIMESTAMP_MAX, max(stored + RESTORE_MARGIN, now_ts))


class SignatureGuard:
    """Signing state of one link that outlives its pymavlink objects; counts what it refused.

    ``counts`` keys: ``accepted`` (verified), ``unsigned`` (no signature: dropped),
    ``bad_signature``, ``replay`` (timestamp not after the stream's last), ``old_stream`` (a new
    stream more than a minute behind us), ``unsigned_radio`` (RADIO_STATUS / RADIO let through
    unverified), ``unknown_unverified`` (a message id the dialect lacks: pymavlink returns it
    before any signature check, so :class:`~companion.link.connection.MavConnection` drops it),
    ``follow_refused`` (a verified timestamp beyond clock + :data:`FOLLOW_AHEAD_MAX`).
    """

    def __init__(
        self,
        secret_key: bytes,
        link_id: int,
        initial_timestamp: int,
        *,
        wall_clock: Callable[[], float],
    ) -> None:
        if len(secret_key) != KEY_LEN:
            raise SigningError(f"the signing key must be {KEY_LEN} bytes, got {len(secret_key)}")
        if not 0 <= link_id <= 255:
            raise SigningError(f"link_id = {link_id!r} must be in [0, 255]")
        self._key = secret_key
        self.link_id = link_id
        self._timestamp = initial_timestamp
        self._wall = wall_clock
        self.streams: dict[tuple[int, int, int], int] = {}
        self.counts: Counter[str] = Counter()
        self._pending: str | None = None  # why the last signed frame failed, for the callback
        self._mav: Any = None

    def __repr__(self) -> str:  # never the key
        return f"SignatureGuard(link_id={self.link_id}, counts={dict(self.counts)})"

    @property
    def timestamp(self) -> int:
        """Our next outgoing timestamp (the live pymavlink one while attached)."""
        if self._mav is not None:
            self._timestamp = int(self._mav.signing.timestamp)
        return self._timestamp

    @property
    def rejected(self) -> int:
        return sum(self.counts[k] for k in ("unsigned", "bad_signature", "replay", "old_stream"))

    def install(self, conn: Any) -> None:
        """Sign on ``conn`` (a mavutil connection) and bind our check to its MAVLink object."""
        ts = max(self.timestamp, clock_timestamp(self._wall()))
        conn.setup_signing(
            self._key,
            sign_outgoing=True,
            allow_unsigned_callback=self._allow_unsigned,
            initial_timestamp=ts,
            link_id=self.link_id,
        )
        mav = conn.mav
        # decode() calls self.check_signature(msgbuf, srcSystem, srcComponent): an instance
        # attribute takes the place of the class's method.
        mav.check_signature = self.check_signature
        self._mav = mav
        self._timestamp = ts

    def detach(self) -> None:
        """The pymavlink object is going away: keep its timestamp."""
        _ = self.timestamp
        self._mav = None

    def advance_to_clock(self) -> None:
        """Never fall behind the wall clock (pymavlink only adds 1 per frame sent), so a peer
        that restarts and meets us as a new stream finds us within its one-minute window."""
        now_ts = clock_timestamp(self._wall())
        if now_ts > self.timestamp:
            self._set_timestamp(now_ts)

    def _set_timestamp(self, ts: int) -> None:
        self._timestamp = ts
        if self._mav is not None:
            self._mav.signing.timestamp = ts

    def check_signature(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        """MAVLink.check_signature with mavlink_signature_check's order: the signature, then
        the stream's timestamp; the stream and our timestamp move only for a verified frame."""
        self._pending = None
        sig_block = bytes(msgbuf[-13:])
        link_id = sig_block[0]
        tlow, thigh = struct.unpack("<IH", sig_block[1:7])
        ts = tlow + (thigh << 32)
        digest = hashlib.sha256(self._key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(digest, sig_block[7:]):
            return self._refuse("bad_signature")
        stream = (link_id, src_system, src_component)
        last = self.streams.get(stream)
        if last is not None and ts <= last:
            return self._refuse("replay")
        if last is None and ts + NEW_STREAM_WINDOW < self.timestamp:
            return self._refuse("old_stream")
        self.streams[stream] = ts
        if ts > self.timestamp:
            cap = clock_timestamp(self._wall()) + FOLLOW_AHEAD_MAX
            if ts <= cap:
                self._set_timestamp(ts)
            else:
                self.counts["follow_refused"] += 1
        self.counts["accepted"] += 1
        return True

    def _refuse(self, reason: str) -> bool:
        self._pending = reason
        return False

    def _allow_unsigned(self, _mav: Any, msg_id: int) -> bool:
        """pymavlink's allow_unsigned_callback: called for unsigned frames and for signed ones
        our check refused; only RADIO_STATUS / RADIO pass."""
        reason = self._pending or "unsigned"
        self._pending = None
        if msg_id in UNSIGNED_ALLOWED_IDS:
            self.counts["unsigned_radio"] += 1
            return True
        if self.counts[reason] == 0:
            _log.warning("signing: first %s frame dropped (message id %d)", reason, msg_id)
        self.counts[reason] += 1
        return False
