"""Benchmark: ``tcu analyze``'s decoding vs cantools' ``decode_message`` on the same log.

Not a test. Usage::

    python tools/bench_analyze.py [--log PATH | --duration 60] [--repeat 3]

Without ``--log`` a ``tcu sim`` run of the ``wot`` scenario (``--duration`` simulated seconds)
is recorded into a temporary folder. The frames are read once (``read_log``, not timed in the
decode figures); then, best of ``--repeat``:

- ``analyze``: grouping the frames per message into numpy arrays, DLC + CRC check of every
  frame, and decoding every signal of every frame (``tcu.replay.log_analysis.decode_table``);
- ``codec``: ``FrameCodec``'s per-frame Python ``MessageCodec.decode`` (every signal);
- ``cantools``: ``Database.decode_message(frame_id, data, decode_choices=False)`` per frame.

It prints frames/s of each and the ratio analyze / cantools, then the end-to-end figure
(read + decode) for reference. Then the two command lines on the same file, each a fresh
process, run in turn ``--repeat`` times, medians: ``cantools decode --single-line DBC < LOG``
(its output to /dev/null) and ``tcu analyze LOG --no-plots`` (which also finds the shifts,
runs the estimator and writes report.json and trace.csv).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tcu.logs.log_reader import read_log  # noqa: E402
from tcu.network.frame_codec import FrameCodec  # noqa: E402
from tcu.replay.frame_table import FrameTable  # noqa: E402
from tcu.replay.log_analysis import decode_table  # noqa: E402


def record(duration_s: float, folder: Path) -> Path:
    from plant_sim.lockstep_runner import LockstepRunner
    from plant_sim.scenario import load_scenario
    from tcu.config import load_config

    log = folder / "bus.log"
    LockstepRunner(load_config(), load_scenario("wot"), bus_log=log).run(duration_s)
    return log


def best(fn, repeat: int) -> float:
    t_best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        t_best = min(t_best, time.perf_counter() - t)
    return t_best


ROOT = Path(__file__).resolve().parents[1]


def command_lines(log: Path, repeat: int, out: Path) -> tuple[list[float], list[float]]:
    """Wall seconds of ``cantools decode`` and of ``tcu analyze`` on LOG, fresh processes in
    turn (so both see the same machine load)."""
    dbc = ROOT / "dbc" / "dct.dbc"
    cantools_cmd = [sys.executable, "-m", "cantools", "decode", "--single-line", str(dbc)]
    tcu_cmd = [sys.executable, "-m", "tcu.cli", "analyze", str(log), "--no-plots"]
    tcu_cmd += ["--out", str(out)]
    t_cantools, t_tcu = [], []
    for _ in range(repeat):
        with open(log, "rb") as stdin:
            t = time.perf_counter()
            subprocess.run(cantools_cmd, stdin=stdin, stdout=subprocess.DEVNULL, check=True)
            t_cantools.append(time.perf_counter() - t)
        t = time.perf_counter()
        subprocess.run(tcu_cmd, stdout=subprocess.DEVNULL, check=True, cwd=ROOT)
        t_tcu.append(time.perf_counter() - t)
    return t_cantools, t_tcu


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", type=Path, help="candump log to decode (default: record a sim run)")
    ap.add_argument("--duration", type=float, default=60.0, help="sim seconds (default 60)")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    codec = FrameCodec()
    with tempfile.TemporaryDirectory() as tmp:
        log = args.log or record(args.duration, Path(tmp))
        known = set(codec.by_id)
        frames = list(read_log(log, known_ids=known))
        n = len(frames)
        if not n:
            print(f"{log}: no DBC frames", file=sys.stderr)
            return 1

        def ours():
            decode_table(FrameTable.collect(frames), codec)

        by_id = codec.by_id

        def per_frame_codec():
            for f in frames:
                by_id[f.arbitration_id].decode(f.data)

        db = codec.db
        decode = db.decode_message

        def cantools_decode():
            for f in frames:
                decode(f.arbitration_id, f.data, decode_choices=False)

        def end_to_end():
            decode_table(FrameTable.collect(read_log(log, known_ids=known)), codec)

        t_ours = best(ours, args.repeat)
        t_codec = best(per_frame_codec, args.repeat)
        t_cantools = best(cantools_decode, args.repeat)
        t_e2e = best(end_to_end, args.repeat)
        cli_cantools, cli_tcu = command_lines(log, args.repeat, Path(tmp) / "analysis")
        lines = sum(1 for _ in open(log, "rb"))

    print(f"log: {log if args.log else f'tcu sim wot, {args.duration:g} s'}: {n} frames")
    print(f"analyze decode (numpy, + CRC check): {n / t_ours:12,.0f} frames/s")
    print(f"FrameCodec.decode per frame:         {n / t_codec:12,.0f} frames/s")
    print(f"cantools decode_message:             {n / t_cantools:12,.0f} frames/s")
    print(f"ratio analyze / cantools:            {t_cantools / t_ours:12.1f}x")
    print(f"end to end (read_log + decode):      {n / t_e2e:12,.0f} frames/s")
    mc, mt = statistics.median(cli_cantools), statistics.median(cli_tcu)
    print(f"command lines on the same {lines} lines, median of {args.repeat}, fresh processes:")
    print(f"  cantools decode --single-line:     {mc:8.2f} s  {lines / mc:12,.0f} lines/s")
    print(f"  tcu analyze --no-plots:            {mt:8.2f} s  {lines / mt:12,.0f} lines/s")
    print(f"  ratio tcu analyze / cantools:      {mc / mt:12.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
