"""What waking up costs on this machine: the floor under bench_daemon.py's CPU (prints figures).

A sender process sends a step's datagrams (two, as ArduPlane's ATTITUDE and
GLOBAL_POSITION_INT) every 1 / --rate-hz s to a loopback socket; the receiver does only what
the daemon's loop does to get them: ``select`` with a timeout, then ``recvfrom`` until the
socket is empty. Its CPU (user + system, % of one core) is what the daemon pays per wake before
any of its own work; ``--work-us`` adds that much busy work per wake, to show the rest adds up
(a wake's cost is not the sum of its instructions on a virtual machine: caches and the vCPU's
wake-up come first).

Then the first touch: a 3x3 pure-Python loop and a numpy 3x3 build and product, timed as the
first thing after an 18 ms sleep (a step's wake) and again right after (median of 300).

    .venv/bin/python bench/bench_wake.py [--rate-hz 50] [--seconds 10] [--work-us 0,100,300]
"""

from __future__ import annotations

import argparse
import os
import select
import socket
import statistics
import sys
import time


def _sender(addr: tuple[str, int], rate_hz: float, seconds: float) -> None:
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    t0 = time.monotonic()
    k = 0
    while time.monotonic() - t0 < seconds:
        k += 1
        while time.monotonic() < t0 + k / rate_hz:
            time.sleep(0.0005)
        tx.sendto(b"a" * 36, addr)
        tx.sendto(b"g" * 40, addr)


def wake_cost(rate_hz: float, seconds: float, work_us: float) -> tuple[float, float, int]:
    """(CPU % of one core, CPU us per wake, wakes) of the receiver."""
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.setblocking(False)
    pid = os.fork()
    if pid == 0:
        try:
            _sender(rx.getsockname(), rate_hz, seconds + 1.0)
        finally:
            os._exit(0)
    try:
        time.sleep(0.5)
        c0, w0, wakes = time.process_time(), time.monotonic(), 0
        while time.monotonic() - w0 < seconds:
            select.select([rx], [], [], 0.05)
            wakes += 1
            try:
                while True:
                    rx.recvfrom(65535)
            except BlockingIOError:
                pass
            end = time.thread_time() + work_us * 1e-6
            while time.thread_time() < end:
                pass
        cpu_s = time.process_time() - c0
    finally:
        os.waitpid(pid, 0)
        rx.close()
    return 100.0 * cpu_s / seconds, cpu_s / max(wakes, 1) * 1e6, wakes


def _python_3x3() -> float:
    a = [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]]
    s = 0.0
    for i in range(3):
        for j in range(3):
            s += a[i][j] * a[j][i]
    return s


def _numpy_3x3() -> float:
    import numpy as np

    a = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]])
    return float((a @ a)[0, 0])


def first_touch_us(f: object, n: int = 300, sleep_s: float = 0.018) -> tuple[float, float]:
    """(median us of ``f()`` as the first thing after ``sleep_s``, median us of the call right
    after it)."""
    assert callable(f)
    f()
    first, second = [], []
    for _ in range(n):
        time.sleep(sleep_s)
        t0 = time.perf_counter_ns()
        f()
        t1 = time.perf_counter_ns()
        f()
        t2 = time.perf_counter_ns()
        first.append(t1 - t0)
        second.append(t2 - t1)
    return statistics.median(first) / 1e3, statistics.median(second) / 1e3


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rate-hz", type=float, default=50.0)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--work-us", default="0,100,300", help="busy work per wake, comma-separated")
    args = ap.parse_args(argv)
    print(f"bench_wake: {args.rate_hz:g} Hz, two datagrams a wake, {args.seconds:g} s each")
    for work in (float(w) for w in args.work_us.split(",")):
        pct, per_wake_us, wakes = wake_cost(args.rate_hz, args.seconds, work)
        print(
            f"  work {work:5.0f} us a wake: CPU {pct:.2f} % of one core, "
            f"{per_wake_us:.0f} us a wake ({wakes} wakes)"
        )
    touches = (("pure-Python 3x3 loop", _python_3x3), ("numpy 3x3 build + product", _numpy_3x3))
    for name, f in touches:
        first, again = first_touch_us(f)
        print(f"  {name}: {first:.1f} us first after an 18 ms sleep, {again:.1f} us again")
    print(f"  load average: {os.getloadavg()[0]:.2f} ({os.cpu_count()} CPUs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
