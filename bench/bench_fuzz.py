"""The long fuzz run of the daemon's receive path (issue 11 "Hostile input"): prints figures.

A plain seeded mutation loop over tests/link/fuzz_rig.py: every input (mutated real and
generated frames, CRC-correct re-framings, truncations, splices, random bytes) goes into a real
Daemon engaged on a clean stream (bytes -> pymavlink parser with robust parsing -> LinkDecoder
-> core -> encoder -> guard), one shipped config after another, a fresh daemon every
``--episode`` inputs. Counted per run: inputs and frames per second, escapes, parser
failures, hangs (an input that took longer than ``--hang-s``), non-finite values reaching the
estimator, the core or a sent message, sent messages outside the allow-list. Every input that
broke an invariant is written to ``--crashers`` (one ``.bin`` per datagram) for the regression
corpus, tests/link/data/fuzz_corpus/.

    .venv/bin/python bench/bench_fuzz.py [--inputs 1000000] [--seed 1] [--crashers DIR]
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tests.link.fuzz_rig import (  # noqa: E402
    CONFIGS,
    ReceiveRig,
    base_corpus,
    inputs,
    sweep_frames,
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--inputs", type=int, default=1_000_000, help="fuzz inputs to run")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--episode", type=int, default=1000, help="inputs per fresh daemon")
    ap.add_argument("--hang-s", type=float, default=1.0, help="an input slower than this hangs")
    ap.add_argument(
        "--restamp", type=float, default=0.7,
        help="fraction of clock-source frames given the current stamp (fuzz_rig.restamp)",
    )  # fmt: skip
    ap.add_argument(
        "--no-sweep", action="store_true", help="skip the systematic field-poisoning sweep"
    )
    ap.add_argument("--crashers", type=Path, default=Path("/tmp/companion_fuzz_crashers"))
    args = ap.parse_args(argv)
    # The daemon logs every status text and reboot it is made to believe: not the figures.
    logging.disable(logging.CRITICAL)
    corpus = base_corpus()
    gen = inputs(args.seed, corpus)
    totals: Counter[str] = Counter()
    findings: list[str] = []
    hangs = 0
    slowest_s = 0.0
    frames = 0
    nbytes = 0
    crashers = 0
    t0 = time.perf_counter()
    done = 0
    episode = 0
    while done < args.inputs:
        rig = ReceiveRig(CONFIGS[episode % len(CONFIGS)])
        episode += 1
        n = min(args.episode, args.inputs - done)
        for _ in range(n):
            inp = next(gen)
            before = sum(rig.bad().values())
            t = time.perf_counter()
            rig.fuzz(inp, restamp_p=args.restamp)
            dt = time.perf_counter() - t
            slowest_s = max(slowest_s, dt)
            if dt > args.hang_s:
                hangs += 1
            frames += len(inp)
            nbytes += sum(len(d) for d in inp)
            if sum(rig.bad().values()) != before or dt > args.hang_s:
                args.crashers.mkdir(parents=True, exist_ok=True)
                for j, d in enumerate(inp):
                    (args.crashers / f"crash_{args.seed}_{done}_{j}.bin").write_bytes(d)
                crashers += 1
        done += n
        totals.update(rig.counts)
        totals["steps"] += rig.steps
        for k, v in rig.daemon.decoder.rejected.items():
            totals["rejected:" + k] += v
        findings.extend(f"[{rig.config_name}] {f}" for f in rig.findings[:3])
        if episode % 100 == 0:
            el = time.perf_counter() - t0
            print(f"  {done} inputs, {el:.0f} s, {done / el:.0f} inputs/s", flush=True)
    wall = time.perf_counter() - t0
    sweep: Counter[str] = Counter()
    sweep_wall = 0.0
    if not args.no_sweep:
        # Each generated frame with one field poisoned, restamped, twice, 50 ms of clean stream
        # between:
        # into one daemon per config (state carries over, as in a long attack).
        frames_ = sweep_frames()
        ts = time.perf_counter()
        for name in CONFIGS:
            rig = ReceiveRig(name)
            for fr in frames_:
                before = sum(rig.bad().values())
                rig.fuzz([fr, fr], restamp_p=1.0)  # twice: a candidate, then its update
                rig.run_clean(0.05)
                if sum(rig.bad().values()) != before:
                    args.crashers.mkdir(parents=True, exist_ok=True)
                    (args.crashers / f"sweep_{name}_{rig.counts['inputs']}.bin").write_bytes(fr)
                    crashers += 1
            sweep.update(rig.bad())
            sweep["inputs"] += rig.counts["inputs"]
            sweep["inputs_engaged"] += rig.counts["inputs_engaged"]
            findings.extend(f"[sweep {name}] {f}" for f in rig.findings[:3])
        sweep_wall = time.perf_counter() - ts
    bad_keys = (
        "escapes",
        "parser_failures",
        "nonfinite_estimator",
        "nonfinite_vehicle",
        "nonfinite_sent",
        "disallowed_sent",
    )
    print(
        f"bench_fuzz: seed {args.seed}, {done} inputs ({frames} datagrams, {nbytes / 1e6:.1f} MB) "
        f"in {wall:.0f} s: {done / wall:.0f} inputs/s, {frames / wall:.0f} datagrams/s; "
        f"{episode} daemons over {len(CONFIGS)} configs"
    )
    print(
        "  invariants: "
        + ", ".join(f"{k} {totals[k]}" for k in bad_keys)
        + f", hangs (> {args.hang_s:g} s) {hangs}; slowest input {slowest_s * 1e3:.1f} ms"
    )
    print(
        f"  coverage: {totals['inputs_engaged']} inputs into an engaged daemon "
        f"({100.0 * totals['inputs_engaged'] / max(1, done):.0f} %), {totals['steps']} control "
        f"steps, {totals['sent']} messages sent"
    )
    if sweep:
        print(
            f"  sweep: {sweep['inputs']} single-field poisonings over {len(CONFIGS)} configs in "
            f"{sweep_wall:.0f} s ({100.0 * sweep['inputs_engaged'] / sweep['inputs']:.0f} % "
            "engaged): " + ", ".join(f"{k} {sweep[k]}" for k in bad_keys)
        )
    rej = sorted(
        ((k[9:], v) for k, v in totals.items() if k.startswith("rejected:")), key=lambda x: -x[1]
    )
    print("  decoder refusals: " + ", ".join(f"{k} {v}" for k, v in rej))
    print(f"  crashers written: {crashers} -> {args.crashers}" if crashers else "  crashers: none")
    for f in findings[:20]:
        print("   ", f)
    return 1 if any(totals[k] + sweep[k] for k in bad_keys) or hangs else 0


if __name__ == "__main__":
    sys.exit(main())
