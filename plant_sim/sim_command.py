"""``tcu sim``: the TCU against the simulated powertrain in lockstep, every frame over CAN."""

from __future__ import annotations

import json
import math
import signal
import sys
import time
from pathlib import Path

import numpy as np

from plant_sim.fault_injection import FAULT_KINDS, FaultInjector, parse_fault
from plant_sim.lockstep_runner import LockstepRunner
from plant_sim.scenario import ScenarioError, builtin_scenarios, load_scenario
from tcu.cli.common import add_bus_options, add_config_options, bus_kwargs
from tcu.config import load_config
from tcu.network.frame_codec import FrameCodec


def register(sub) -> None:
    p = sub.add_parser(
        "sim",
        help="run the TCU against the simulated powertrain (default: demo scenario)",
        description="Closed loop in virtual time: the plant steps at plant.step_ms, the TCU "
        "every tcu.cycle_ms, and every frame goes through the DBC codec and an "
        "in-process python-can bus. Writes bus.log (candump), trace.csv, "
        "report.json and plots/ into --out.",
    )
    p.add_argument(
        "--scenario",
        default="demo",
        metavar="NAME|FILE",
        help="built-in scenario name or a scenario TOML file (default: demo); "
        "--list-scenarios shows them",
    )
    p.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="simulated seconds (default: the scenario's own length)",
    )
    p.add_argument(
        "--out", metavar="DIR", help="output folder (default: a new runs/<time>-<scenario>)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise (default 0)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--list-scenarios", action="store_true", help="list built-in scenarios and exit")
    p.add_argument("--quiet", action="store_true", help="no progress or table")
    p.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="KIND[:ARG]@START[-END]",
        help="inject a fault over [START, END) s, e.g. frame_loss:ENGINE_STATUS@12-13 "
        "(repeatable; --list-faults lists the kinds)",
    )
    p.add_argument("--list-faults", action="store_true", help="list fault kinds and exit")
    p.add_argument(
        "--realtime",
        action="store_true",
        help="run TCU and plant in real time, each on its own bus handle on the "
        "interface given by -i/-c (default: python-can virtual); the report is "
        "then measured from the recorded bus log, as `tcu analyze` does",
    )
    add_bus_options(p)
    add_config_options(p)
    p.set_defaults(func=run)


def _out_dir(args, scenario_name: str) -> Path:
    if args.out:
        out = Path(args.out)
    else:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        out = Path("runs") / f"{stamp}-{scenario_name}"
        n = 1
        while out.exists():
            n += 1
            out = Path("runs") / f"{stamp}-{scenario_name}-{n}"
    out.mkdir(parents=True, exist_ok=True)
    return out


def _clean(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.generic):
        return _clean(obj.item())
    return obj


def run(args) -> int:
    if args.list_scenarios:
        for name, desc in builtin_scenarios().items():
            print(f"{name:10s} {desc}")
        return 0
    if args.list_faults:
        for kind, desc in FAULT_KINDS.items():
            print(f"{kind:26s} {desc}")
        return 0
    cfg = load_config(args.config, args.set)
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        raise ValueError(str(exc)) from None
    duration = args.duration if args.duration else scenario.duration_s
    if not duration or duration <= 0:
        raise ValueError("--duration must be > 0 seconds")
    faults = []
    if args.fault:
        codec = FrameCodec()
        signals = {s.name for m in codec.sent_by("PLANT") for s in m.signals} - {"CRC", "COUNTER"}
        faults = [parse_fault(spec, set(codec.messages), signals) for spec in args.fault]
    out = _out_dir(args, scenario.name)
    if args.realtime:
        return _run_realtime(args, cfg, scenario, duration, out)
    runner = LockstepRunner(
        cfg, scenario, seed=args.seed, bus_log=out / "bus.log", trace_csv=out / "trace.csv"
    )
    if faults:
        runner.faults = FaultInjector(faults, runner.codec, args.seed)
    if not args.quiet and duration > 20:
        runner.progress = _progress_printer(sys.stderr)
    _interrupt_on_signals()
    result = runner.run(duration)
    if runner.progress and sys.stderr.isatty():
        print("\r" + " " * 40 + "\r", end="", file=sys.stderr)
    report = build_report(result, cfg, scenario.name)
    if faults:
        from plant_sim.fault_report import fault_entries

        report["faults"] = fault_entries(
            faults, result.controller.supervisor.events, result.trace, cfg
        )
    (out / "report.json").write_text(json.dumps(_clean(report), indent=2) + "\n")
    if not args.no_plots and not result.interrupted:
        from tcu.analysis.run_plots import write_plots

        write_plots(_arrays(result.trace), report["metrics_report"], out / "plots")
    if not args.quiet:
        print_table(report, out)
    if result.interrupted:
        print(
            f"interrupted at t = {result.sim_duration_s:.2f} s; outputs so far are in {out}",
            file=sys.stderr,
        )
        return 130
    return 0


def _progress_printer(stream):
    """On a terminal one line rewritten in place; into a file or pipe a whole line at each
    tenth of the run, so a log of the run reads line by line."""
    if stream.isatty():

        def progress(t, total):
            print(f"\r  t = {t:7.1f} / {total:.0f} s", end="", file=stream, flush=True)

        return progress
    next_t = [0.0]

    def progress_lines(t, total):
        if t >= next_t[0]:
            print(f"  t = {t:7.1f} / {total:.0f} s", file=stream, flush=True)
            next_t[0] = t + total / 10.0

    return progress_lines


def _interrupt_on_signals() -> None:
    """Ctrl-C and SIGTERM stop the run cleanly (also when started in the background, where
    the shell leaves SIGINT ignored): the runner closes its files and the report is written."""

    def stop(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, stop)


def _arrays(trace: dict) -> dict:
    return {k: np.asarray(v, dtype=float) for k, v in trace.items()}


def build_report(result, cfg: dict, scenario_name: str) -> dict:
    from tcu.analysis.shift_metrics import compute_report

    arrays = _arrays(result.trace)
    metrics = (
        compute_report(arrays)
        if len(arrays["t_s"]) > 2
        else {"launches": [], "shifts": [], "estimator": {}}
    )
    ctl = result.controller
    report = {
        "scenario": scenario_name,
        "sim_duration_s": result.sim_duration_s,
        "wall_s": result.wall_s,
        "realtime_factor": result.sim_duration_s / result.wall_s if result.wall_s > 0 else None,
        "frames": result.frames,
        "interrupted": result.interrupted,
        "final": {
            "gear": int(arrays["gear"][-1]) if len(arrays["gear"]) else 0,
            "vehicle_speed_kph": float(arrays["vehicle_speed_kph"][-1])
            if len(arrays["t_s"])
            else 0.0,
        },
        "launches": metrics["launches"],
        "shifts": metrics["shifts"],
        "estimator": metrics["estimator"],
        "summary": metrics.get("summary", {}),
        "limits": {
            "max_engine_speed_rpm": float(arrays["engine_speed_rpm"].max())
            if len(arrays["t_s"])
            else 0.0,
            "stalled": bool(arrays["stalled"].max() > 0) if len(arrays["t_s"]) else False,
            "max_clutch_temp_c": float(max(arrays["cl1_temp_c"].max(), arrays["cl2_temp_c"].max()))
            if len(arrays["t_s"])
            else 0.0,
        },
        "learned_mu_correction": list(ctl.adapt.correction) if ctl else None,
        "dtcs": [
            {"dtc": d.display, "name": d.name, "status": ctl.supervisor.dtc.status(d.code)}
            for d in ctl.supervisor.dtc.definitions
            if ctl.supervisor.dtc.status(d.code) & 0x08
        ]
        if ctl
        else [],
        "driver_events": [[t, text] for t, text in result.events],
        "config": cfg,
    }
    report["metrics_report"] = metrics
    return report


def print_table(report: dict, out: Path) -> None:
    rows = []
    for la in report["launches"]:
        rows.append(
            (
                "launch",
                f"{la['t_start']:.2f}",
                f"{la['duration_s']:.2f}",
                "-",
                "-",
                _f(la.get("peak_jerk_mps3")),
                "-",
                "-",
                _f(la.get("clutch_energy_kj"), 2),
                "-",
            )
        )
    for s in report["shifts"]:
        rows.append(
            (
                f"{s['from']}->{s['to']} {s['type']}",
                f"{s['t_start']:.2f}",
                _f(s["duration_s"], 2),
                _f(s["torque_phase_s"], 2),
                _f(s["inertia_phase_s"], 2),
                _f(s["peak_jerk_mps3"]),
                _f(s["engine_flare_rpm"], 0),
                _f(s["torque_hole_pct"], 0),
                _f(s["clutch_energy_kj"], 2),
                _f(s["tie_up_kj"], 3),
            )
        )
    head = ("event", "t_s", "dur_s", "tq_s", "in_s", "jerk", "flare", "hole%", "E_kJ", "tieup_kJ")
    widths = [max(len(str(r[i])) for r in [head, *rows]) for i in range(len(head))]
    print("  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True)))
    for r in rows:
        print("  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)))
    est = report["estimator"]
    print(
        f"estimator: rms {_f(est.get('rms_error_nm'))} Nm, max {_f(est.get('max_error_nm'))} Nm "
        f"over {est.get('samples', 0)} samples"
    )
    fin = report["final"]
    print(
        f"{report['scenario']}: {report['sim_duration_s']:.1f} s simulated in "
        f"{report['wall_s']:.1f} s ({report['realtime_factor']:.0f}x real time), final gear "
        f"{fin['gear']} at {fin['vehicle_speed_kph']:.1f} km/h; outputs in {out}"
    )


def _f(v, digits: int = 1) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def _run_realtime(args, cfg: dict, scenario, duration: float, out: Path) -> int:
    """Both nodes in real time over a real bus; metrics from the recorded log."""
    from plant_sim.run_cli import run_realtime_closed_loop
    from tcu.replay.log_analysis import analyze_log

    if args.fault:
        raise ValueError("--fault works in lockstep only (use it without --realtime)")
    kw = bus_kwargs(args)
    result = run_realtime_closed_loop(
        cfg,
        scenario,
        duration,
        bus_options=kw or None,
        seed=args.seed,
        log_path=out / "bus.log",
        trace_path=out / "plant_trace.csv",
    )
    analysis = analyze_log(out / "bus.log", cfg, out, plots=not args.no_plots)
    report = analysis.report
    report["scenario"] = scenario.name
    report["realtime"] = {
        "tcu": result["tcu"],
        "plant": result["plant"],
        "bus": kw or {"interface": "virtual"},
    }
    report["config"] = cfg
    (out / "report.json").write_text(json.dumps(_clean(report), indent=2) + "\n")
    if not args.quiet:
        for side in ("tcu", "plant"):
            print(f"{side}: {result[side]}")
        print(f"{len(report['shifts'])} shifts, max gear {result['max_gear']}; outputs in {out}")
    return 0
