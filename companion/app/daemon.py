"""The daemon loop (issue 6 "The loop"): sockets, clock and signals around the pure core.

One iteration: wait for a packet or the next step; decode what arrived into the core; every
``period_s`` of *vehicle* time (``1 / output.rate_hz``, or a lowered stream rate's period after
a refusal) call ``core.step`` and send what it decided; then the
housekeeping (our HEARTBEAT at 1 Hz, systemd's watchdog, stream requests, link-loss checks).
Vehicle samples streamed at about the step rate are each answered as they arrive (a setpoint
leaves right after the state it answers); faster streams are decimated to the rate. The
heartbeat and the watchdog are only sent from here: a stuck loop stops both. Setpoint None sends
nothing at all.
"""

from __future__ import annotations

import gc
import logging
import math
import select
import signal
import statistics
import threading
import time
from array import array
from collections import Counter, deque
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any, Protocol

from companion.app.steplog import StepLog
from companion.config import ARDUPLANE_MAX_STREAM_HZ, Config
from companion.core_types import (
    AttitudeTargetEcho,
    AutopilotStatus,
    CoreOutput,
    SupervisionState,
    TargetSample,
    VehicleSample,
)
from companion.geometry.geodesy import LocalFrame
from companion.link.clock import VehicleClock
from companion.link.connection import MavConnection
from companion.link.decode import READ_TYPES, LinkDecoder, LinkEvent, Refusal
from companion.link.encode import SetpointEncoder, named_value_message, statustext_messages
from companion.link.guard import MAV_CMD_SET_MESSAGE_INTERVAL
from companion.link.identity import AutopilotPin, TargetFilter
from companion.link.prefilter import message_ids
from companion.link.requests import heartbeat_message, stream_requests
from companion.link.signing import (
    RESTORE_MARGIN,
    SAVE_PERIOD_S,
    UNSIGNED_ALLOWED_IDS,
    SignatureGuard,
    SigningError,
    TimestampStore,
    checked_state_path,
    clock_timestamp,
    load_key,
    start_timestamp,
)
from companion.link.stream_rate import StreamRate

_log = logging.getLogger("companion.daemon")

HEARTBEAT_PERIOD_S = 1.0
STREAM_RETRY_S = 5.0
HOME_WAIT_S = 5.0
_MAX_WAIT_S = 0.05
# Spacing of vehicle samples: the median of this many recent stamp differences, so one gap or
# one burst (a late stream catching up) does not switch the scheduling mode.
_INTERVAL_WINDOW = 15
# Messages parsed between two step checks (~3 ms of pymavlink), and chunks per poll.
POLL_CHUNK = 100
EXIT_REFUSED = 2  # a refused start, as a refused config (cli.EXIT_USAGE)
LATENCY_SAMPLES = 200_000  # the exit summary's percentiles: the last this many steps
POLL_CHUNKS = 20
SIGNING_STATS_PERIOD_S = 60.0  # the signing counters are logged this often when they changed


class Core(Protocol):
    """What the loop needs of companion.core.CompanionCore."""

    def on_vehicle(self, s: VehicleSample) -> None: ...
    def on_target(self, s: TargetSample) -> None: ...
    def on_autopilot_status(self, s: AutopilotStatus) -> None: ...
    def on_attitude_target(self, s: AttitudeTargetEcho) -> None: ...
    def on_link(self, connected: bool, t_s: float) -> None: ...
    def set_control_period(self, period_s: float) -> None: ...
    def step(self, t_s: float, *, log_row: bool = True) -> CoreOutput: ...


class Notifier(Protocol):
    watchdog_interval_s: float | None

    def ready(self, status: str = "") -> None: ...
    def watchdog(self) -> None: ...
    def stopping(self) -> None: ...
    def status(self, text: str) -> None: ...


def _default_core(config: Config) -> Core:
    from companion.core import CompanionCore

    core: Core = CompanionCore(config)
    return core


class Daemon:
    """One run of the companion against one autopilot link (and an optional target link)."""

    def __init__(
        self,
        config: Config,
        *,
        log_dir: str | Path | None = None,
        notifier: Notifier | None = None,
        core_factory: Callable[[Config], Core] = _default_core,
        monotonic: Callable[[], float] = time.monotonic,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        self.config = config
        self.notifier = notifier
        self._mono = monotonic
        self._wall = wall_clock  # only for the MAVLink 2 signing timestamp (its epoch is UTC)
        self.core = core_factory(config)
        log_dir = log_dir if log_dir is not None else config.log.dir
        self.log_dir = Path(log_dir) if log_dir is not None else None
        self._tlog: Any = None
        self._steplog: StepLog | None = None
        link, tgt = config.link, config.target
        self.decoder = LinkDecoder(
            profile=config.vehicle.profile,
            style=config.output.style,
            pin=AutopilotPin(
                link.autopilot_sysid, link.autopilot_compid, exclude_sysids=frozenset({tgt.sysid})
            ),
            target=TargetFilter(tgt.sysid, tgt.compid),
            target_source=tgt.source,
            frame=(
                LocalFrame(config.origin.lat_deg, config.origin.lon_deg, config.origin.alt_m)
                if config.origin is not None
                else None
            ),
            default_airspeed_m_s=config.vehicle.airspeed_m_s,
            clock=VehicleClock(rate_max=link.time_rate_max),
        )
        self.encoder: SetpointEncoder | None = None
        self.autopilot: MavConnection | None = None
        self.target_link: MavConnection | None = None
        self.state: SupervisionState | None = None
        self.steps = 0
        self.refusals: Counter[tuple[int, int]] = Counter()  # (command, result) refused
        self._set_stream_rate(config.output.rate_hz)  # stream_rate, period_s: lowered on refusal
        self.latency_s = LatencyRing(LATENCY_SAMPLES)  # wall: arrival -> sent
        self.latency_cpu_s = LatencyRing(LATENCY_SAMPLES)  # this thread's CPU in between
        self._stop = threading.Event()
        self._last_step_t: float | None = None
        self._last_sample_t: float | None = None
        self._answered_sample_t: float | None = None  # stamp of the last sample a step answered
        self._intervals: deque[float] = deque(maxlen=_INTERVAL_WINDOW)  # recent sample spacings
        self._sample_interval_s: float | None = None  # their median
        self._fresh_arrival: float | None = None  # perf_counter of an unanswered vehicle sample
        self._fresh_arrival_cpu = 0.0  # thread_time at that arrival
        self._last_hb_rx_mono: float | None = None
        self._last_hb_tx_mono = -math.inf
        self._last_watchdog_mono = -math.inf
        self._last_stream_req_mono = -math.inf
        self._last_vehicle_mono = -math.inf
        self._first_fix_mono: float | None = None
        self._track_resets: dict[str, int] = {}
        self._link_lost = False
        self._ready = False
        self._mode: str | None = None
        self._armed = False
        # PX4 only: the proof-of-life stream before OFFBOARD is allowed until the pilot first
        # leaves OFFBOARD; after that nothing is sent until the vehicle is disarmed (new flight).
        self._px4_prestream_ok = True
        # MAVLink 2 signing (link.signing_key_file): one guard per signed link, the store.
        self.signing: list[SignatureGuard] = []
        self.signing_store: TimestampStore | None = None
        self._signing_saved_mono = -math.inf
        self._signing_saved_ts = 0
        self._signing_logged_mono = -math.inf
        self._signing_logged: dict[str, int] = {}

    # -- lifecycle --------------------------------------------------------------------------
    def stop(self) -> None:
        """Ask the loop to end (signal handlers and tests call this)."""
        self._stop.set()

    def open(self) -> None:
        """Open the logs and the connections. The signing key first: a refused one leaves
        no log file behind. A start that cannot be is a :class:`StartupError` naming what."""
        ap_guard, target_guard = self._setup_signing()
        if self.log_dir is not None:
            from companion.app.tlog import TlogWriter

            try:
                self.log_dir.mkdir(parents=True, exist_ok=True)
                self._tlog = TlogWriter(self.log_dir / "companion.tlog")
                self._steplog = StepLog(self.log_dir / "steps.csv")
                if self._steplog.set_aside is not None:
                    _log.warning(
                        "steps.csv had another header: kept as %s, a new steps.csv started",
                        self._steplog.set_aside,
                    )
            except OSError as exc:
                raise StartupError(
                    f"log directory {str(self.log_dir)!r} (log.dir or --log-dir): cannot write "
                    f"there: {exc.strerror or exc}"
                ) from None
        sysid = self.config.link.autopilot_sysid or 1
        # Without a tlog, no packet's bytes are copied out for it.
        hook = self._on_packet if self._tlog is not None else None
        # what the decoder reads, and the radio's unsigned status the signing guard passes
        read_ids = message_ids(READ_TYPES) | UNSIGNED_ALLOWED_IDS
        self.autopilot = MavConnection(
            self.config.link.autopilot,
            source_system=sysid,
            source_component=self.config.link.source_compid,
            on_packet=hook,
            name="autopilot",
            signing=ap_guard,
            profile=self.config.vehicle.profile,
            style=self.config.output.style,
            read_ids=read_ids,
        )
        if self.config.target.link:
            self.target_link = MavConnection(
                self.config.target.link,
                source_system=sysid,
                source_component=self.config.link.source_compid,
                on_packet=hook,
                name="target",
                signing=target_guard,
                profile=self.config.vehicle.profile,
                style=self.config.output.style,
                read_ids=read_ids,
            )
        _log.info(
            "connected %s (profile %s, style %s, law %s, %.0f Hz)%s",
            self.config.link.autopilot,
            self.config.vehicle.profile,
            self.config.output.style,
            self.config.guidance.law,
            self.config.output.rate_hz,
            f"; target link {self.config.target.link}" if self.target_link else "",
        )

    def _setup_signing(self) -> tuple[SignatureGuard | None, SignatureGuard | None]:
        """The guards of link.signing_key_file (None, None without it); the timestamp starts
        at max(stored + 1 min, clock) and is saved at once, so a crash before the first
        periodic save still restarts past every timestamp this run used."""
        lk = self.config.link
        if lk.signing_key_file is None:
            return None, None
        key = load_key(lk.signing_key_file)
        store = TimestampStore(checked_state_path(lk.signing_state_file))
        ts0 = start_timestamp(store.load(), clock_timestamp(self._wall()))
        link_id = lk.signing_link_id or 1
        ap = SignatureGuard(key, link_id, ts0, wall_clock=self._wall)
        tgt = None
        if self.config.target.link and not lk.signing_unsigned_target_link:
            tgt = SignatureGuard(key, link_id + 1, ts0, wall_clock=self._wall)
        del key
        self.signing = [g for g in (ap, tgt) if g is not None]
        self.signing_store = store
        self._save_signing(self._mono())
        _log.info(
            "MAVLink 2 signing on (link id %d%s); timestamp file %s",
            link_id,
            (
                f", target link {link_id + 1}"
                if tgt is not None
                else (", target link unsigned" if self.config.target.link else "")
            ),
            store.path,
        )
        return ap, tgt

    def _signing_timestamp(self) -> int:
        return max(g.timestamp for g in self.signing)

    def _save_signing(self, mono: float) -> None:
        if self.signing_store is None or not self.signing:
            return
        for g in self.signing:
            g.advance_to_clock()
        ts = self._signing_timestamp()
        self.signing_store.save(ts)
        self._signing_saved_ts = ts
        self._signing_saved_mono = mono

    def _signing_housekeeping(self, mono: float) -> None:
        """Save the timestamp every SAVE_PERIOD_S, or sooner once it ran half the restore
        margin past the last save (a verified peer's timestamp it followed); log the counters
        every SIGNING_STATS_PERIOD_S when they changed."""
        if not self.signing:
            return
        if (
            mono - self._signing_saved_mono >= SAVE_PERIOD_S
            or self._signing_timestamp() - self._signing_saved_ts >= RESTORE_MARGIN // 2
        ):
            self._save_signing(mono)
        if mono - self._signing_logged_mono >= SIGNING_STATS_PERIOD_S:
            counts = self.signing_counts()
            if counts != self._signing_logged:
                _log.info("signing: %s", _counts_text(counts))
                self._signing_logged = counts
            self._signing_logged_mono = mono

    def signing_counts(self) -> dict[str, int]:
        """The guards' counters summed over the signed links (signing.SignatureGuard)."""
        total: dict[str, int] = {}
        for g in self.signing:
            for k, v in g.counts.items():
                total[k] = total.get(k, 0) + v
        return dict(sorted(total.items()))

    def close(self) -> None:
        for conn in (self.autopilot, self.target_link):
            if conn is not None:
                conn.close()
        self._save_signing(self._mono())
        if self._tlog is not None:
            self._tlog.close()
            self._tlog = None
        if self._steplog is not None:
            self._steplog.close()
            self._steplog = None

    def run(self, stop_event: threading.Event | None = None) -> int:
        """Loop until stopped; 0 on a clean stop."""
        if stop_event is not None:
            self._stop = stop_event
        self.open()
        # Start-up (numpy, pymavlink's dialect) leaves ~5 x 10^4 long-lived objects (~10^5
        # while scipy came with filterpy); a full collection traversing them pauses the loop.
        # Frozen, the collector only scans what the run itself allocates.
        gc.collect()
        gc.freeze()
        try:
            while not self._stop.is_set():
                self.iterate()
        finally:
            # Streaming has stopped (no step runs after the loop): the autopilot's own
            # timeout takes over. Only then tell systemd.
            if self.notifier is not None:
                self.notifier.stopping()
            self._log_summary()
            self.close()
        return 0

    # -- one iteration ----------------------------------------------------------------------
    def iterate(self) -> None:
        self._wait(self._wait_s())
        mono = self._mono()
        self._poll(mono)
        self._check_link(mono)
        self._maybe_step(mono)
        self._housekeeping(mono)
        self._signing_housekeeping(mono)

    def _fds(self) -> list[int]:
        fds = []
        for conn in (self.autopilot, self.target_link):
            fd = conn.fileno() if conn is not None else None
            if fd is not None:
                fds.append(fd)
        return fds

    def _wait_s(self) -> float:
        if self.autopilot is not None and not self.autopilot.drained:
            return 0.0  # left waiting by the poll's budget, some of it where select cannot see
        wait = _MAX_WAIT_S
        clock = self.decoder.clock
        if self._last_step_t is not None and clock.started:
            due_t = self._last_step_t + self._fallback_s()
            wait = min(wait, clock.mono_at(due_t) - self._mono())
        return max(0.0, wait)

    def _wait(self, timeout_s: float) -> None:
        fds = self._fds()
        if not fds:
            time.sleep(timeout_s)
            return
        try:
            select.select(fds, [], [], timeout_s)
        except InterruptedError:
            pass
        except (OSError, ValueError):
            time.sleep(min(timeout_s, 0.01))  # a connection being reopened

    def _poll(self, mono: float) -> None:
        """Read what is waiting, ``POLL_CHUNK`` messages at a time with a step check between
        chunks: a flood of other systems' traffic (issue 11: 10,000 msg/s) is parsed around
        the control steps instead of ahead of them (at most ``POLL_CHUNKS`` chunks per call)."""
        assert self.autopilot is not None
        for _ in range(POLL_CHUNKS):
            msgs = self.autopilot.recv_all(POLL_CHUNK)
            for msg in msgs:
                self._dispatch(self.decoder.handle(msg, mono), mono)
            if msgs:
                mono = self._mono()
                self._maybe_step(mono)
            if self.autopilot.drained:
                break  # nothing left: asking again would only find the socket empty
        if self.target_link is not None:
            for msg in self.target_link.recv_all():
                self._dispatch(self.decoder.handle(msg, mono, from_target_link=True), mono)

    def _dispatch(self, events: list[Any], mono: float) -> None:
        for ev in events:
            if isinstance(ev, VehicleSample):
                self.core.on_vehicle(ev)
                self.stream_rate.position(ev.t_s)
                self._fresh_arrival = time.perf_counter()
                self._fresh_arrival_cpu = time.thread_time()
                if self._last_sample_t is not None and ev.t_s > self._last_sample_t:
                    self._intervals.append(ev.t_s - self._last_sample_t)
                    self._sample_interval_s = statistics.median(self._intervals)
                self._last_sample_t = ev.t_s
                self._last_vehicle_mono = mono
            elif isinstance(ev, TargetSample):
                self.core.on_target(ev)
            elif isinstance(ev, AttitudeTargetEcho):
                self.core.on_attitude_target(ev)
            elif isinstance(ev, AutopilotStatus):
                if ev.mode != self._mode:
                    _log.info("autopilot mode %s (armed=%s)", ev.mode, ev.armed)
                    if self._mode == self.decoder.engage_mode and self._px4_prestream_ok:
                        self._px4_prestream_ok = False
                    self._mode = ev.mode
                if not ev.armed:
                    self._px4_prestream_ok = True
                self._armed = ev.armed
                self.core.on_autopilot_status(ev)
            elif isinstance(ev, LinkEvent):
                self._link_event(ev, mono)
        if self.decoder.first_fix is not None and self._first_fix_mono is None:
            self._first_fix_mono = mono

    def _link_event(self, ev: LinkEvent, mono: float) -> None:
        assert self.autopilot is not None
        if ev.kind == "latched":
            _log.info("autopilot latched: sysid %d compid %d", ev.sysid, ev.compid)
        elif ev.kind == "heartbeat":
            first = self._last_hb_rx_mono is None
            self._last_hb_rx_mono = mono
            if first:
                self.autopilot.set_source_system(ev.sysid)
                self.autopilot.pin_peer(ev.sysid, ev.compid)
                if self.target_link is not None:
                    self.target_link.set_source_system(ev.sysid)
                _log.info("first heartbeat from autopilot %d/%d", ev.sysid, ev.compid)
                self._request_streams(mono)
                self._send(heartbeat_message())
                self._last_hb_tx_mono = mono
                if self.notifier is not None and not self._ready:
                    self.notifier.ready(f"autopilot {ev.sysid}/{ev.compid} heard")
                self._ready = True
            elif self._link_lost:
                self._link_lost = False
                _log.warning("autopilot link regained")
                if self.decoder.clock.started:
                    self.core.on_link(True, self.decoder.clock.now(mono))
                self._request_streams(mono)
                if self.notifier is not None:
                    self.notifier.status("autopilot link regained")
        elif ev.kind == "reboot":
            _log.warning("autopilot reboot detected (time_boot_ms went backwards)")
            # its streams are back at their defaults, maybe under another SCHED_LOOP_RATE
            self._set_stream_rate(self.config.output.rate_hz)
            self._request_streams(mono)
        elif ev.kind == "refused":
            self._refused(ev.detail)
        elif ev.kind == "home" and self.decoder.frame is None:
            self._set_origin(*ev.detail, source="HOME_POSITION")

    def _refused(self, r: Refusal) -> None:
        """A COMMAND_ACK refusing one of ours, logged the 1st, 10th, 100th ... time for each
        (command, result): a refusal repeated each step must not flood the journal. ACKs to
        other systems or components (a ground station's, a router's) are not ours."""
        assert self.autopilot is not None
        ours = (self.autopilot.source_system, self.config.link.source_compid)
        if (r.target_system, r.target_component) not in (ours, (0, 0)):
            return
        if r.command == MAV_CMD_SET_MESSAGE_INTERVAL:
            self.stream_rate.refused()
        key = (r.command, r.result)
        self.refusals[key] += 1
        n = self.refusals[key]
        if n != 10 ** round(math.log10(n)):
            return
        times = "" if n == 1 else f" ({n} times so far)"
        cfg = self.config
        if r.command == MAV_CMD_SET_MESSAGE_INTERVAL:
            why = "a stream is not at the rate asked"
            if cfg.vehicle.profile == "ardupilot" and cfg.output.rate_hz > ARDUPLANE_MAX_STREAM_HZ:
                why = (
                    f"output.rate_hz = {cfg.output.rate_hz:g} Hz is above ArduPlane's 0.8 x "
                    f"SCHED_LOOP_RATE (GCS_MAVLINK::set_message_interval: 40 Hz at its default "
                    f"50); a lower rate is asked if the positions stay slow"
                )
            _log.warning(
                "autopilot refused a stream rate (%s: %s)%s: %s",
                r.command_name,
                r.result_name,
                times,
                why,
            )
        else:
            _log.warning("autopilot refused %s: %s%s", r.command_name, r.result_name, times)

    def _set_origin(self, lat: float, lon: float, alt: float, *, source: str) -> None:
        self.decoder.frame = LocalFrame(lat, lon, alt)
        _log.info("mission origin from %s: %.7f %.7f %.1f m", source, lat, lon, alt)

    def _check_link(self, mono: float) -> None:
        if self._last_hb_rx_mono is None or self._link_lost:
            return
        if mono - self._last_hb_rx_mono > self.config.link.heartbeat_timeout_s:
            self._link_lost = True
            _log.warning(
                "autopilot link lost: no heartbeat for %.1f s", mono - self._last_hb_rx_mono
            )
            if self.decoder.clock.started:
                self.core.on_link(False, self.decoder.clock.now(mono))
            if self.notifier is not None:
                self.notifier.status("autopilot link lost")

    def _ensure_encoder(self) -> SetpointEncoder | None:
        if self.encoder is None and self.decoder.frame is not None:
            pinned = self.decoder.pin.pinned
            if pinned is None:
                return None
            out = self.config.output
            self.encoder = SetpointEncoder(
                profile=self.config.vehicle.profile,
                style=out.style,
                frame=self.decoder.frame,
                target_system=pinned[0],
                target_component=pinned[1],
                airspeed_m_s=self.config.vehicle.airspeed_m_s,
                roll_limit_deg=self.config.vehicle.roll_limit_deg,
                turn_efficiency=self.config.vehicle.turn_efficiency,
                ardupilot_waypoint_message=out.ardupilot_waypoint_message,
                command_period_s=out.command_period_s,
            )
        return self.encoder

    def _samples_drive(self) -> bool:
        """Vehicle samples come at least as often as steps: answer each one as it arrives."""
        dt = self._sample_interval_s
        return dt is not None and dt <= 1.1 * self.period_s

    def _fallback_s(self) -> float:
        """Vehicle time after the last step at which the clock steps without a new sample."""
        return 1.5 * self.period_s if self._samples_drive() else self.period_s

    def _maybe_step(self, mono: float) -> None:
        """Step every ``period_s`` of vehicle time, aligned on vehicle-sample arrivals.

        Samples at about the rate (median spacing 3/4 to 1.1 periods) are each answered at
        once, a late one and the on-time one after it alike; faster ones are decimated: a fresh
        sample is answered if its stamp is at least 3/4 of a period after the last answered one.
        Either way the clock steps only if samples stop for 1.5 periods, and the next sample
        re-aligns the phase. Slower samples: the clock keeps the rate and a fresh sample
        arriving past half a period is answered at once.
        """
        clock = self.decoder.clock
        if not clock.started or self._ensure_encoder() is None:
            return
        t = clock.now(mono)
        last = self._last_step_t
        if last is not None and t <= last:
            return  # the clock is held (stamps behind a time already handed out): no step twice
        fresh = self._fresh_arrival is not None
        sample_t = self._last_sample_t
        if last is None:
            due = True
        elif self._samples_drive() and fresh and sample_t is not None:
            anchor = self._answered_sample_t
            dt = self._sample_interval_s
            every = dt is not None and dt >= 0.75 * self.period_s
            gap = math.inf if anchor is None else sample_t - anchor
            due = gap > 0.0 and (every or gap >= 0.75 * self.period_s)
        else:
            since = t - last
            due = since >= self._fallback_s() or (fresh and since >= 0.5 * self.period_s)
        if not due:
            return
        self._step(t)
        self._last_step_t = t
        if fresh:
            self._answered_sample_t = sample_t

    def _time_boot_ms(self, t_s: float) -> int:
        last = self.decoder.last_time_boot_ms
        dt = t_s - self.decoder.clock.vehicle_time(last)
        return max(0, min(2**32 - 1, int(last + max(0.0, dt) * 1000.0)))

    def _step(self, t: float) -> None:
        assert self.encoder is not None
        out = self.core.step(t, log_row=self._steplog is not None)
        if out.state != self.state:
            _log.info(
                "supervision %s -> %s", self.state.value if self.state else "-", out.state.value
            )
            self.state = out.state
        boot_ms = self._time_boot_ms(t)
        msgs = self.encoder.encode(
            out.setpoint,
            state=out.state,
            t_s=t,
            time_boot_ms=boot_ms,
            vehicle=self.decoder.last_vehicle,
        )
        if (
            not msgs
            and out.setpoint is None
            and self._px4_prestream_ok
            and self._armed
            and not self._link_lost
            and self._mode is not None
            and self._mode != self.decoder.engage_mode
        ):
            msgs = self.encoder.proof_of_life(
                time_boot_ms=boot_ms, vehicle=self.decoder.last_vehicle
            )
        for m in msgs:
            self._send(m)
        if msgs and self._fresh_arrival is not None:
            self.latency_s.append(time.perf_counter() - self._fresh_arrival)
            self.latency_cpu_s.append(time.thread_time() - self._fresh_arrival_cpu)
        self._fresh_arrival = None
        for st in out.status_texts:
            _log.log(_severity_level(st.severity), "status: %s", st.text)
            for m in statustext_messages(st):
                self._send(m)
        for name, value in out.named_values:
            if math.isfinite(value):
                self._send(named_value_message(name, value, boot_ms))
        if self._steplog is not None and out.log_row:
            self._steplog.write(out.log_row)
        self.steps += 1

    def _housekeeping(self, mono: float) -> None:
        # With a configured sysid our identity is known from the start, so an udpout link
        # can announce itself first; a latched one waits to hear the autopilot.
        known = self._last_hb_rx_mono is not None or self.config.link.autopilot_sysid is not None
        if known and mono - self._last_hb_tx_mono >= HEARTBEAT_PERIOD_S:
            self._send(heartbeat_message())
            self._last_hb_tx_mono = mono
        interval = self.notifier.watchdog_interval_s if self.notifier is not None else None
        if interval and mono - self._last_watchdog_mono >= interval:
            assert self.notifier is not None
            self.notifier.watchdog()
            self._last_watchdog_mono = mono
        if (
            self._last_hb_rx_mono is not None
            and not self._link_lost
            and mono - self._last_vehicle_mono > 2.0
            and mono - self._last_stream_req_mono > STREAM_RETRY_S
        ):
            self._request_streams(mono)
        self._lower_stream_rate(mono)
        if (
            self.decoder.frame is None
            and self.decoder.first_fix is not None
            and self._first_fix_mono is not None
            and mono - self._first_fix_mono > HOME_WAIT_S
        ):
            _log.warning("no HOME_POSITION after %.0f s: origin at the first fix", HOME_WAIT_S)
            self._set_origin(*self.decoder.first_fix, source="the first position fix")
        self._log_track_resets()

    def _log_track_resets(self) -> None:
        """One warning per target-track reset (a teleport, a restarted target clock), so the
        log accounts for each, not only the exit summary's counts."""
        rejections = getattr(getattr(self.core, "estimator", None), "rejections", None)
        if rejections is None:
            return
        for reason in ("reset_glitch", "reset_backwards"):
            n = int(rejections.get(reason, 0))
            seen = self._track_resets.get(reason, 0)
            if n > seen:
                _log.warning("target track reset (%s): %d so far", reason, n)
                self._track_resets[reason] = n

    def _request_streams(self, mono: float, *, home: bool = True) -> None:
        pinned = self.decoder.pin.pinned
        if pinned is None:
            return
        for m in stream_requests(pinned, self.stream_rate.asked_hz, home=home):
            self._send(m)
        self._last_stream_req_mono = mono
        self.stream_rate.requested()

    def _set_stream_rate(self, rate_hz: float) -> None:
        """Ask the streams at ``rate_hz`` from now on, and step on their samples at it."""
        self.stream_rate: StreamRate = StreamRate(rate_hz)
        self._stream_exhausted_logged = False
        self._set_period()

    def _set_period(self) -> None:
        """Step at the stream rate asked, and tell the core that each command is flown for it."""
        self.period_s = 1.0 / self.stream_rate.asked_hz
        self.core.set_control_period(self.period_s)

    def _lower_stream_rate(self, mono: float) -> None:
        """After a refused stream interval with the positions slow, ask the next lower rate
        (link/stream_rate.py) and step at it; without HOME_POSITION's requests, so that a
        refusal of those cannot walk the rate down."""
        was_hz = self.stream_rate.asked_hz
        lowered = self.stream_rate.fall_back()
        if lowered is not None:
            measured_hz, lower_hz = lowered
            _log.warning(
                "positions at %.1f Hz after a refused stream rate of %g Hz: asking %g Hz",
                measured_hz,
                was_hz,
                lower_hz,
            )
            self._set_period()
            self._request_streams(mono, home=False)
        elif self.stream_rate.exhausted and not self._stream_exhausted_logged:
            self._stream_exhausted_logged = True
            _log.error(
                "the autopilot refused every stream rate down to %g Hz: positions at %.1f Hz",
                was_hz,
                self.stream_rate.measured_hz,
            )

    def _send(self, msg: Any) -> None:
        assert self.autopilot is not None
        self.autopilot.send(msg)

    def _on_packet(self, raw: bytes, sent: bool) -> None:
        if self._tlog is not None:
            self._tlog.write(raw, time.time_ns() // 1000)

    def _log_summary(self) -> None:
        rej = dict(self.decoder.rejected)
        p50, p99 = _percentiles_ms(self.latency_s)
        c50, c99 = _percentiles_ms(self.latency_cpu_s)
        _log.info(
            "stopped after %d steps; latency p50 %.3f ms p99 %.3f ms (CPU p50 %.3f ms p99 "
            "%.3f ms); rejected %s",
            self.steps,
            p50,
            p99,
            c50,
            c99,
            rej or "nothing",
        )
        clk = self.decoder.clock
        estimator = getattr(self.core, "estimator", None)  # a test's stand-in core has none
        est = {k: v for k, v in getattr(estimator, "rejections", {}).items() if v}
        _log.info(
            "vehicle clock: %d reboot(s), %d forward jump(s), %d candidate base(s) discarded, "
            "%d stamp(s) over time_rate_max; target samples refused: %s",
            clk.reboots,
            clk.forward_jumps,
            clk.candidates_discarded,
            clk.over_rate_max,
            est or "none",
        )
        if self.signing:
            _log.info("signing: %s", _counts_text(self.signing_counts()))


def _counts_text(counts: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in counts.items()) or "no frames"


class StartupError(RuntimeError):
    """A start refused before the loop: the text names the key or path and why."""


class LatencyRing:
    """The last ``n`` step latencies in a buffer allocated (and touched) at start: a deque of
    floats grew the resident set by ~13 MB over a 6 h soak before it filled (issue 11)."""

    def __init__(self, n: int) -> None:
        self._a = array("d", bytes(8 * n))
        self._n, self._i, self._full = n, 0, False

    def append(self, value: float) -> None:
        self._a[self._i] = value
        self._i = (self._i + 1) % self._n
        self._full = self._full or self._i == 0

    def __len__(self) -> int:
        return self._n if self._full else self._i

    def values(self) -> list[float]:
        return self._a.tolist() if self._full else self._a[: self._i].tolist()


def _percentiles_ms(ring: LatencyRing) -> tuple[float, float]:
    v = sorted(ring.values())
    if not v:
        return math.nan, math.nan
    return v[len(v) // 2] * 1e3, v[min(len(v) - 1, int(0.99 * len(v)))] * 1e3


def _severity_level(severity: int) -> int:
    if severity <= 3:
        return logging.ERROR
    if severity == 4:
        return logging.WARNING
    return logging.INFO


def run(
    config: Config,
    *,
    log_dir: str | Path | None = None,
    stop_event: threading.Event | None = None,
    notifier: Notifier | None = None,
    core_factory: Callable[[Config], Core] = _default_core,
) -> int:
    """Run the daemon until SIGTERM / SIGINT / ``stop_event``; 0 on a clean stop, 1 on failure,
    :data:`EXIT_REFUSED` when the start is refused (the signing key, the log directory)."""
    daemon = Daemon(config, log_dir=log_dir, notifier=notifier, core_factory=core_factory)
    previous: dict[signal.Signals, Any] = {}
    if threading.current_thread() is threading.main_thread():

        def _on_signal(signum: int, frame: FrameType | None) -> None:
            _log.info("signal %d: stopping", signum)
            daemon.stop()

        for sig in (signal.SIGTERM, signal.SIGINT):
            previous[sig] = signal.signal(sig, _on_signal)
    try:
        return daemon.run(stop_event)
    except (SigningError, StartupError) as exc:  # names the key and the path, never a key's bytes
        _log.error("%s", exc)
        return EXIT_REFUSED
    except Exception:
        _log.exception("daemon failed")
        return 1
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
