"""Per-shift table: ``tcu analyze`` of a ``tcu sim`` run's bus log against that run's report.

Not a test. Usage::

    python tools/analyze_vs_sim.py [--scenario demo] [--seed 0] [--set KEY=VALUE ...]

Runs ``tcu sim`` (no plots) and ``tcu analyze`` on its ``bus.log`` in a temporary folder and
prints, per shift, the sim's t_start / t_end / duration / peak jerk beside the analysis' (t_end
and t_start as differences in ms), then the launches and the worst |t_end| difference.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from tcu.cli import main as tcu_main


def _f(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}"


def table(sim: dict, an: dict) -> list[str]:
    ws, gs = sim["shifts"], an["shifts"]
    src = an.get("metrics_report", {}).get("sources", {}).get("t_end")
    lines = [
        f"{len(ws)} shifts in the sim's report, {len(gs)} found by analyze (t_end from {src})",
        f"{'shift':<6} {'type':<20} {'t_start':>7} {'d_start':>7} {'t_end':>7} {'d_end':>6} "
        f"{'dur sim':>7} {'dur an':>7} {'jerk sim':>8} {'jerk an':>8}",
    ]
    worst = 0.0
    for a, b in zip(gs, ws, strict=False):
        d_end = (a["t_end"] - b["t_end"]) * 1000.0
        worst = max(worst, abs(d_end))
        lines.append(
            f"{b['from']}->{b['to']:<3} {b['type']:<20} {b['t_start']:7.2f} "
            f"{(a['t_start'] - b['t_start']) * 1000.0:7.0f} {b['t_end']:7.2f} {d_end:6.0f} "
            f"{b['duration_s']:7.2f} {a['duration_s']:7.2f} "
            f"{_f(b['peak_jerk_mps3']):>8} {_f(a['peak_jerk_mps3']):>8}"
        )
    for a, b in zip(an["launches"], sim["launches"], strict=False):
        d_end = (a["t_end"] - b["t_end"]) * 1000.0
        lines.append(
            f"launch {b['t_start']:.2f} s: t_end {b['t_end']:.2f} s, analyze {d_end:+.0f} ms, "
            f"duration {b['duration_s']:.2f} / {a['duration_s']:.2f} s"
        )
    lines.append(f"worst |t_end difference| over the shifts: {worst:.0f} ms")
    return lines


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="demo")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        sim_dir, an_dir = Path(tmp) / "sim", Path(tmp) / "an"
        extra = [a for kv in args.set for a in ("--set", kv)]
        sim_args = ["sim", "--scenario", args.scenario, "--seed", str(args.seed)]
        tcu_main([*sim_args, "--out", str(sim_dir), "--no-plots", "--quiet", *extra])
        log = str(sim_dir / "bus.log")
        tcu_main(["analyze", log, "--out", str(an_dir), "--no-plots", "--quiet"])
        sim = json.loads((sim_dir / "report.json").read_text())
        an = json.loads((an_dir / "report.json").read_text())
    print(f"{args.scenario} (seed {args.seed}):")
    print("\n".join(table(sim, an)))


if __name__ == "__main__":
    main()
