#!/usr/bin/env python3
"""Real-time benchmark: the TCU and the plant, each on its own cyclic executive.

For each cycle time (default 10 and 5 ms) it prints, per node: overruns, wake-up lateness
p50/p99/max, compute time p50/p99/max, and bus calls per cycle (recv/send), plus the clock
reads and sleeps per cycle and an estimate of the system calls per cycle.

- ``native``: both nodes in one process, two threads, python-can ``virtual`` bus (its
  recv/send are queue operations, not system calls; natively clock reads go through the
  vDSO, so the system calls per cycle are the sleep's).
- ``uml``: ``tools/vcan-run`` (User-Mode Linux, kernel vcan0), ``plant-sim run`` and
  ``tcu run`` as two processes on socketcan. Every recv/send on the raw socket, every clock
  read and the sleep (clock_gettime + clock_nanosleep) are system calls there (~20 µs
  each, DESIGN.md §5); the estimate is recv + send + clock reads + 2·sleeps.

Beside the nodes runs the witness, an idle cyclic loop (every 1 ms, the nodes' priority;
row ``idle``): its late wake-ups (> 2 ms) are the machine's stalls. After each run a line
says how many of each node's overruns overlap one of them.

Usage: tools/bench_realtime.py [--duration 60] [--cycles 10,5] [--no-native] [--no-uml]
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

COLUMNS = (
    ("mode", "{:<6}"),
    ("cycle", "{:>5}"),
    ("node", "{:<5}"),
    ("cycles", "{:>6}"),
    ("overruns", "{:>8}"),
    ("lat p50", "{:>7}"),
    ("lat p99", "{:>7}"),
    ("lat max", "{:>7}"),
    ("cmp p50", "{:>7}"),
    ("cmp p99", "{:>7}"),
    ("cmp max", "{:>7}"),
    ("recv/c", "{:>6}"),
    ("send/c", "{:>6}"),
    ("clk/c", "{:>5}"),
    ("sys/c", "{:>5}"),
)


def header() -> str:
    return "  ".join(fmt.format(name) for name, fmt in COLUMNS) + "   (times in ms)"


def row(mode: str, cycle_ms: float, node: str, s: dict) -> str:
    if mode in ("uml", "vcan"):  # socketcan: raw-socket recv/send are system calls
        syscalls = (
            s["recv_calls_per_cycle"]
            + s["send_calls_per_cycle"]
            + s["clock_reads_per_cycle"]
            + 2 * s["sleeps_per_cycle"]
        )
    else:
        syscalls = s["sleeps_per_cycle"]  # clock_nanosleep; clock reads are vDSO
    vals = (
        mode,
        f"{cycle_ms:g}",
        node,
        s["cycles"],
        s["overruns"],
        f"{s['lateness_p50_ms']:.3f}",
        f"{s['lateness_p99_ms']:.3f}",
        f"{s['lateness_max_ms']:.2f}",
        f"{s['compute_p50_ms']:.3f}",
        f"{s['compute_p99_ms']:.3f}",
        f"{s['compute_max_ms']:.2f}",
        f"{s['recv_calls_per_cycle']:.2f}",
        f"{s['send_calls_per_cycle']:.2f}",
        f"{s['clock_reads_per_cycle']:.2f}",
        f"{syscalls:.1f}",
    )
    return "  ".join(fmt.format(v) for v, (_, fmt) in zip(vals, COLUMNS, strict=True))


def bench_native(cycle_ms: float, duration: float, rt_priority: int | None) -> dict:
    from plant_sim.run_cli import run_realtime_closed_loop
    from tcu.config import load_config

    cfg = load_config(overrides=[f"tcu.cycle_ms={cycle_ms}"])
    with tempfile.TemporaryDirectory() as tmp:
        wj = Path(tmp) / "idle.json"
        witness = subprocess.Popen(witness_cmd(duration, rt_priority, wj), cwd=ROOT)
        res = run_realtime_closed_loop(
            cfg, "demo", duration, plant_cycle_ms=cycle_ms, rt_priority=rt_priority
        )
        witness.wait()
        idle = json.loads(wj.read_text()) if wj.exists() else None
    return {"tcu": res["tcu"], "plant": res["plant"], "idle": idle, "max_gear": res["max_gear"]}


def uml_host_wrapper(fifo: int | None, nice: int | None, cpus: str | None) -> list[str]:
    """The host command prefix the UML guest runs under (it applies to all its host processes):
    ``chrt -f N`` (SCHED_FIFO), ``nice -n N``, ``taskset -c CPUS``."""
    wrap = []
    if cpus:
        wrap += ["taskset", "-c", cpus]
    if nice is not None:
        wrap += ["nice", "-n", str(nice)]
    if fifo:
        wrap += ["chrt", "-f", str(fifo)]
    return wrap


# The witness: a cyclic executive with nothing to do, run beside the nodes (natively as a
# process of its own, in UML as a third process in the guest) every WITNESS_PERIOD_MS, with
# the nodes' priority. Its wake-ups later than WITNESS_LATE_MS are what the operating
# system alone gives; an overrun of a node that overlaps one of them is the machine's (the
# whole process or guest did not run), not the node's.
WITNESS_PERIOD_MS = 1.0
WITNESS_LATE_MS = 2.0
IDLE_LOOP = (
    "import json, sys; from tcu.realtime.cyclic_executive import CyclicExecutive; "
    "period, duration, late = float(sys.argv[1]), float(sys.argv[2]), float(sys.argv[5]); "
    "prio, out = sys.argv[3], sys.argv[4]; "
    "ex = CyclicExecutive(period, lambda t: None, rt_priority=int(prio) or None, "
    "late_threshold_s=late); "
    "st = ex.run(duration); open(out, 'w').write(json.dumps(st.summary()))"
)


def witness_cmd(duration: float, rt_priority: int | None, out: Path) -> list:
    return [
        sys.executable,
        "-c",
        IDLE_LOOP,
        str(WITNESS_PERIOD_MS / 1000.0),
        str(duration),
        str(rt_priority or 0),
        str(out),
        str(WITNESS_LATE_MS / 1000.0),
    ]


def shared_stalls(node: dict, idle: dict | None, margin_s: float = 0.001) -> tuple[int, int]:
    """(late cycles that overran, how many of them overlap a late wake-up of the idle loop
    running beside the node on the same clock). A stall both share is the machine's."""
    events = [e for e in node.get("late_events", []) if e[3] > 0]
    if idle is None:
        return len(events), 0
    spans = [(d, d + lat) for d, lat, _c, _k in idle.get("late_events", [])]
    shared = 0
    for d, lat, comp, _k in events:
        a, b = d - margin_s, d + lat + comp + margin_s
        if any(s0 < b and s1 > a for s0, s1 in spans):
            shared += 1
    return len(events), shared


def bench_uml(
    cycle_ms: float, duration: float, rt_priority: int | None = None, host_wrap: list[str] = ()
) -> dict | None:
    vcan_run = ROOT / "tools" / "vcan-run"
    if not vcan_run.exists():
        print("uml: tools/vcan-run missing", file=sys.stderr)
        return None
    check = subprocess.run(
        [sys.executable, str(vcan_run), "--check"], capture_output=True, text=True
    )
    if check.returncode != 0:
        print(f"uml: vcan-run cannot provide vcan0: {check.stderr.strip()}", file=sys.stderr)
        return None
    mode = check.stdout.split()[0] if check.stdout.split() else "?"
    py = sys.executable
    rt = f"--rt-priority {rt_priority}" if rt_priority else ""
    tcu = "import sys; from tcu.cli import main; sys.exit(main(sys.argv[1:]))"
    plant = "import sys; from plant_sim.cli import main; sys.exit(main(sys.argv[1:]))"
    with tempfile.TemporaryDirectory() as tmp:
        tj, pj, wj = Path(tmp) / "tcu.json", Path(tmp) / "plant.json", Path(tmp) / "idle.json"
        witness = shlex.join(witness_cmd(duration, rt_priority, wj))
        script = textwrap.dedent(
            f"""
            cd {ROOT}
            {py} -c '{plant}' run -i socketcan -c vcan0 --cycle-ms {cycle_ms} --quiet {rt} \\
                --wait-tcu 60 --duration {duration + 60} --stats-json {pj} & P=$!
            {witness} & W=$!
            {py} -c '{tcu}' run -i socketcan -c vcan0 --set tcu.cycle_ms={cycle_ms} \\
                --duration {duration} --stats-json {tj} --quiet {rt}
            R=$?
            kill -TERM $P; wait $P; wait $W
            exit $R
            """
        )
        res = subprocess.run(
            [
                *host_wrap,
                py,
                str(vcan_run),
                "--timeout",
                str(duration + 120),
                "--",
                "bash",
                "-c",
                script,
            ],
            capture_output=True,
            text=True,
        )
        if res.returncode != 0 or not tj.exists() or not pj.exists():
            print(f"uml run failed (exit {res.returncode}):\n{res.stderr}", file=sys.stderr)
            return None
        t, p = json.loads(tj.read_text()), json.loads(pj.read_text())
        idle = json.loads(wj.read_text()) if wj.exists() else None
    return {"tcu": t, "plant": p, "idle": idle, "max_gear": t.get("max_gear"), "vcan_mode": mode}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="seconds per run (default 60)")
    ap.add_argument("--cycles", default="10,5", help="cycle times in ms (default 10,5)")
    ap.add_argument("--no-native", action="store_true")
    ap.add_argument("--no-uml", action="store_true")
    ap.add_argument(
        "--rt-priority", type=int, help="SCHED_FIFO priority for both nodes, if allowed"
    )
    ap.add_argument(
        "--uml-host-fifo",
        type=int,
        metavar="N",
        help="run the UML guest under host SCHED_FIFO priority N (chrt; needs root)",
    )
    ap.add_argument(
        "--uml-host-nice",
        type=int,
        metavar="N",
        help="run the UML guest at host nice N (negative needs root)",
    )
    ap.add_argument(
        "--uml-host-cpus",
        metavar="LIST",
        help="pin the UML guest's host processes to these CPUs (taskset -c LIST)",
    )
    ap.add_argument("--json", metavar="FILE", help="write all figures as JSON")
    args = ap.parse_args(argv)
    cycles = [float(c) for c in args.cycles.split(",") if c.strip()]
    results = []
    host_wrap = uml_host_wrapper(args.uml_host_fifo, args.uml_host_nice, args.uml_host_cpus)
    print(header(), flush=True)
    for c in cycles:
        runs = []
        if not args.no_native:
            runs.append(("native", lambda c=c: bench_native(c, args.duration, args.rt_priority)))
        if not args.no_uml:
            runs.append(
                (
                    "uml",
                    lambda c=c: bench_uml(c, args.duration, args.rt_priority, host_wrap),
                )
            )
        for mode, fn in runs:
            try:
                r = fn()
            except Exception as exc:  # noqa: BLE001 — report and go on with the next run
                print(f"{mode} {c:g} ms: failed: {type(exc).__name__}: {exc}", file=sys.stderr)
                continue
            if r is None:
                continue
            # "vcan": vcan-run found kernel CAN on this host and ran natively on vcan0.
            label = "native" if mode == "native" else ("uml" if r["vcan_mode"] == "uml" else "vcan")
            for node in ("tcu", "plant"):
                print(row(label, c, node, r[node]))
            if r["idle"] is not None:
                print(row(label, WITNESS_PERIOD_MS, "idle", r["idle"]))
            shares = []
            for node in ("tcu", "plant"):
                n, shared = shared_stalls(r[node], r["idle"])
                shares.append(f"{node} {n} overran ({shared} while the idle loop stalled)")
            print(
                f"{'':<6}  {'':>5}  max gear reached by the TCU: {r['max_gear']}; "
                "late cycles: " + ", ".join(shares),
                flush=True,
            )
            results.append({"mode": label, "cycle_ms": c, **r})
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
