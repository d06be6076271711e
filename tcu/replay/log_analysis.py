"""Offline analysis of a recorded CAN log: a trace from the frames alone, shift metrics, plots.

``analyze_log(path, cfg)`` reads the log (:func:`tcu.logs.log_reader.read_log`), drops frames
that fail their DLC or CRC check, decodes every message with numpy (``frame_table``), and
samples each signal on a uniform grid (default 10 ms from the log's first frame): the value of
the latest frame at or before the sample time, NaN before the first frame and while the message
is older than its DBC timeout. From that trace it runs the TCU's clutch-torque estimator
(:class:`tcu.clutch_torque_estimator.ClutchTorqueEstimator` with the nominal vehicle model, the
clutch maps and on-line friction learning, as seed §8.5.4 does with proving-ground data) to get
its own clutch torques, synthesizes the clutch states the metrics' ``t_end`` rule needs
(:func:`synthesize_clutch_states`: ``cl1/2_locked`` from engine vs shaft speed,
``cl1/2_capacity_est_nm`` from the roller positions), computes
:func:`tcu.analysis.shift_metrics.compute_report` and writes the plots.

Trace columns (``TRACE_SIGNALS`` maps the plain ones to ``MESSAGE.Signal``): ``shift_from`` /
``shift_to`` are ``TCU_STATUS.ShiftFromGear`` / ``TargetGear`` while ``tcu_phase`` is a shift
phase (4..7) and 0 otherwise, as the simulator's trace has them; ``cl1/2_torque_est_nm`` are this
analysis' estimates, ``tcu_cl1/2_torque_est_nm`` what the TCU itself sent in TCU_ESTIMATES.
"""

from __future__ import annotations

import inspect
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tcu.calibration import calibration
from tcu.clutch_adaptation import ClutchAdaptation
from tcu.clutch_model import ClutchMap, geometries_from_config
from tcu.clutch_torque_estimator import ClutchTorqueEstimator
from tcu.logs.log_reader import LogReadStats, read_log
from tcu.network.frame_codec import FrameCodec
from tcu.replay.frame_table import FrameTable, decode_message, e2e_ok
from tcu.vehicle_model import VehicleModel

#: trace column -> (message, signal)
TRACE_SIGNALS: dict[str, tuple[str, str]] = {
    "vehicle_speed_kph": ("WHEEL_SPEEDS", "VehicleSpeed"),
    "vehicle_accel_mps2": ("WHEEL_SPEEDS", "LongAccel"),
    "brake_pct": ("WHEEL_SPEEDS", "BrakePedal"),
    "brake_switch": ("WHEEL_SPEEDS", "BrakeSwitch"),
    "engine_speed_rpm": ("ENGINE_STATUS", "EngineSpeed"),
    "engine_torque_nm": ("ENGINE_STATUS", "EngineTorqueActual"),
    "pedal_pct": ("ENGINE_STATUS", "AccelPedalPos"),
    "stalled": ("ENGINE_STATUS", "EngineStalled"),
    "shaft1_speed_rpm": ("TRANS_SPEEDS", "InputShaft1Speed"),
    "shaft2_speed_rpm": ("TRANS_SPEEDS", "InputShaft2Speed"),
    "output_speed_rpm": ("TRANS_SPEEDS", "OutputSpeed"),
    "cl1_roller_mm": ("CLUTCH_GEAR_STATUS", "Cl1RollerPos"),
    "cl2_roller_mm": ("CLUTCH_GEAR_STATUS", "Cl2RollerPos"),
    "odd_gear": ("CLUTCH_GEAR_STATUS", "OddGearEngaged"),
    "even_gear": ("CLUTCH_GEAR_STATUS", "EvenGearEngaged"),
    "selector": ("DRIVER_CONTROLS", "SelectorLever"),
    "cl1_roller_cmd_mm": ("TCU_ACTUATOR_CMD", "Cl1RollerCmd"),
    "cl2_roller_cmd_mm": ("TCU_ACTUATOR_CMD", "Cl2RollerCmd"),
    "odd_gear_target": ("TCU_ACTUATOR_CMD", "OddGearTarget"),
    "even_gear_target": ("TCU_ACTUATOR_CMD", "EvenGearTarget"),
    "torque_req_mode": ("TCU_TORQUE_REQ", "TorqueReqMode"),
    "torque_req_nm": ("TCU_TORQUE_REQ", "TorqueRequest"),
    "torque_req_fast": ("TCU_TORQUE_REQ", "TorqueReqFast"),
    "gear": ("TCU_STATUS", "CurrentGear"),
    "target_gear": ("TCU_STATUS", "TargetGear"),
    "tcu_phase": ("TCU_STATUS", "ShiftPhase"),
    "shift_type": ("TCU_STATUS", "ShiftType"),
    "drive_mode": ("TCU_STATUS", "DriveMode"),
    "tcu_shift_from_gear": ("TCU_STATUS", "ShiftFromGear"),
    "tcu_cl1_torque_est_nm": ("TCU_ESTIMATES", "Cl1TorqueEst"),
    "tcu_cl2_torque_est_nm": ("TCU_ESTIMATES", "Cl2TorqueEst"),
    "cl1_temp_est_c": ("TCU_ESTIMATES", "Cl1TempEst"),
    "cl2_temp_est_c": ("TCU_ESTIMATES", "Cl2TempEst"),
    "mu_corr1": ("TCU_TIMING", "MuCorrection1"),
    "mu_corr2": ("TCU_TIMING", "MuCorrection2"),
}
DERIVED_COLUMNS = (
    "shift_from",
    "shift_to",
    "cl1_torque_est_nm",
    "cl2_torque_est_nm",
    "cl1_locked",
    "cl2_locked",
    "cl1_capacity_est_nm",
    "cl2_capacity_est_nm",
)
TRACE_COLUMNS = ("t_s", *TRACE_SIGNALS, *DERIVED_COLUMNS)
SHIFT_PHASES = (4, 5, 6, 7)
# Lock-up from speeds (see synthesize_clutch_states): a clutch is locked at every sample of a
# window LOCK_HOLD_S long in which each slip |engine - shaft| is within LOCK_SLIP_RPM, the mean
# slip within LOCK_MEAN_SLIP_RPM and the modelled capacity at least LOCK_MIN_CAPACITY_NM.
LOCK_SLIP_RPM = 15.0
LOCK_MEAN_SLIP_RPM = 4.0
LOCK_HOLD_S = 0.04
LOCK_MIN_CAPACITY_NM = 10.0
_EPS = 1e-6  # candump timestamps have microseconds
# What the estimator needs at a sample (else that sample has no estimate: NaN).
_ESTIMATOR_INPUTS = (
    "vehicle_speed_kph",
    "vehicle_accel_mps2",
    "output_speed_rpm",
    "shaft1_speed_rpm",
    "shaft2_speed_rpm",
    "engine_speed_rpm",
    "engine_torque_nm",
    "cl1_roller_mm",
    "cl2_roller_mm",
    "odd_gear",
    "even_gear",
)


@dataclass
class DecodedLog:
    """Every valid frame of every known message, decoded, times relative to the first frame."""

    t0: float
    duration_s: float
    frames: int
    t: dict[str, np.ndarray]  # message -> sorted relative times
    values: dict[str, dict[str, np.ndarray]]  # message -> signal -> values
    e2e: dict[str, dict[str, int]]  # message -> {"frames", "dlc", "crc"}


@dataclass
class AnalysisResult:
    trace: dict[str, np.ndarray]
    report: dict[str, Any]


def decode_log(
    path: str | Path, codec: FrameCodec | None = None, stats: LogReadStats | None = None
) -> DecodedLog:
    """Read and decode a log: DLC/CRC-failing frames dropped (counted), each message sorted."""
    codec = codec or FrameCodec()
    stats = stats if stats is not None else LogReadStats()
    table = FrameTable.collect(read_log(path, known_ids=set(codec.by_id), stats=stats))
    return decode_table(table, codec)


def decode_table(table: FrameTable, codec: FrameCodec) -> DecodedLog:
    t0 = table.first_timestamp_s if table.first_timestamp_s is not None else 0.0
    times: dict[str, np.ndarray] = {}
    values: dict[str, dict[str, np.ndarray]] = {}
    e2e: dict[str, dict[str, int]] = {}
    t_last = 0.0
    for fid, mf in table.messages.items():
        mc = codec.by_id.get(fid)
        if mc is None:
            continue
        ok, counts = e2e_ok(mf, mc)
        e2e[mc.name] = {"frames": len(mf), **counts}
        good = mf.select(ok).sorted_by_time()
        rel = good.t - t0
        times[mc.name] = rel
        values[mc.name] = decode_message(good.words, mc)
        if len(rel):
            t_last = max(t_last, float(rel[-1]))
    return DecodedLog(t0, t_last, table.frames, times, values, e2e)


def sample_trace(decoded: DecodedLog, codec: FrameCodec, dt_s: float = 0.01) -> dict:
    """Zero-order-hold samples of every TRACE_SIGNALS column on ``k·dt_s`` (NaN when stale)."""
    if dt_s <= 0:
        raise ValueError("the sample period must be > 0")
    n = int(math.floor(decoded.duration_s / dt_s + 1e-6)) + 1
    grid = np.arange(n, dtype=np.float64) * dt_s
    trace: dict[str, np.ndarray] = {"t_s": grid}
    cache: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for col, (msg, sig) in TRACE_SIGNALS.items():
        t = decoded.t.get(msg)
        if t is None or not len(t):
            trace[col] = np.full(n, np.nan)
            continue
        if msg not in cache:
            idx = np.searchsorted(t, grid + _EPS, side="right") - 1
            timeout = codec[msg].timeout_s
            age = grid - t[np.maximum(idx, 0)]
            valid = (idx >= 0) & (age <= timeout + _EPS)
            cache[msg] = (np.maximum(idx, 0), valid)
        idx, valid = cache[msg]
        trace[col] = np.where(valid, decoded.values[msg][sig][idx], np.nan)
    phase = trace["tcu_phase"]
    in_shift = np.isin(phase, SHIFT_PHASES)
    trace["shift_from"] = np.where(in_shift, trace["tcu_shift_from_gear"], 0.0)
    trace["shift_to"] = np.where(in_shift, trace["target_gear"], 0.0)
    return trace


def make_estimator(cfg: dict, cycle_s: float) -> tuple[ClutchTorqueEstimator, tuple, Any]:
    """The TCU's estimator, clutch maps and friction adaptation, calibrated as the TCU's."""
    cal = calibration(cfg)
    est = cal.estimator
    model = VehicleModel.from_config(cfg)
    geo = geometries_from_config(cfg["clutch"])
    maps = (ClutchMap(geo[0]), ClutchMap(geo[1]))
    adapt = ClutchAdaptation(
        cfg["clutch"]["mu_nominal"],
        est.adapt_gain,
        est.adapt_min_torque_nm,
        est.adapt_min_slip_rpm,
        est.mu_correction_min,
        est.mu_correction_max,
    )
    # Optional calibrations, passed when this estimator version takes them.
    optional = {
        "mesh_efficiency": getattr(est, "mesh_efficiency", None),
        "shaft_drag_nm": cfg.get("driveline", {}).get("shaft_drag_nm"),
        "shaft_viscous_nms_per_rad": cfg.get("driveline", {}).get("shaft_viscous_nms_per_rad"),
    }
    params = inspect.signature(ClutchTorqueEstimator).parameters
    kwargs = {k: v for k, v in optional.items() if k in params and v is not None}
    estimator = ClutchTorqueEstimator(
        model, cycle_s, est.accel_window_s, est.use_accelerometer, **kwargs
    )
    return estimator, maps, adapt


def estimate_clutch_torque(trace: dict, cfg: dict, dt_s: float) -> dict[str, Any]:
    """Run the estimator over the sampled trace; fills cl1/2_torque_est_nm; returns stats."""
    estimator, maps, adapt = make_estimator(cfg, dt_s)
    params = inspect.signature(estimator.update).parameters
    engine_side = "engine_torque_nm" in params
    n = len(trace["t_s"])
    cols = {c: trace[c].tolist() for c in _ESTIMATOR_INPUTS}
    brake = trace["brake_pct"].tolist()
    brake_sw = trace["brake_switch"].tolist()
    t_list = trace["t_s"].tolist()
    out1 = [math.nan] * n
    out2 = [math.nan] * n
    cases: dict[str, int] = {}
    k_of = (maps[0].k_of_roller, maps[1].k_of_roller)
    isnan = math.isnan
    names = _ESTIMATOR_INPUTS
    for i in range(n):
        row = [cols[c][i] for c in names]
        if any(isnan(x) for x in row):
            continue
        v, acc, out_rpm, s1, s2, ne, te, x1, x2, odd, even = row
        k = (k_of[0](x1), k_of[1](x2))
        slip = (ne - s1, ne - s2)
        gears = (int(odd), int(even))
        mu_hat = (adapt.mu_hat(0), adapt.mu_hat(1))
        if engine_side:
            b, bs = brake[i], brake_sw[i]
            braking = (not isnan(bs) and bs >= 0.5) or (not isnan(b) and b > 0.2)
            est = estimator.update(
                t_list[i], v, acc, out_rpm, (s1, s2), gears, k, mu_hat, slip, te, ne, braking
            )
        else:
            est = estimator.update(t_list[i], v, acc, out_rpm, (s1, s2), gears, k, mu_hat, slip)
        trusted = est.case in ("single", "both_slipping")
        adapt.update(0, est.cl1_nm, k[0], slip[0], trusted and gears[0] != 0)
        adapt.update(1, est.cl2_nm, k[1], slip[1], trusted and gears[1] != 0)
        out1[i] = est.cl1_nm
        out2[i] = est.cl2_nm
        cases[est.case] = cases.get(est.case, 0) + 1
    trace["cl1_torque_est_nm"] = np.asarray(out1)
    trace["cl2_torque_est_nm"] = np.asarray(out2)
    return {
        "samples_estimated": int(sum(cases.values())),
        "samples_without_inputs": int(n - sum(cases.values())),
        "cases": cases,
        "learned_mu_correction": [float(c) for c in adapt.correction],
    }


def _lock_from_slip(slip: np.ndarray, hold: int, can_hold: np.ndarray | None = None) -> np.ndarray:
    """Samples inside some window of `hold` consecutive samples whose slips are all within
    LOCK_SLIP_RPM and whose mean is within LOCK_MEAN_SLIP_RPM, and where `can_hold` (if given)
    is True at every sample (NaN slip: not locked)."""
    n = len(slip)
    locked = np.zeros(n, dtype=bool)
    if n < hold:
        return locked
    ok = np.isfinite(slip)
    if can_hold is not None:
        ok &= can_hold
    s = np.where(ok, slip, np.inf)
    win = np.lib.stride_tricks.sliding_window_view(s, hold)
    good = np.all(np.abs(win) <= LOCK_SLIP_RPM, axis=1)
    with np.errstate(invalid="ignore"):
        good &= np.abs(win.mean(axis=1)) <= LOCK_MEAN_SLIP_RPM
    # dilate each good window start over the window's samples
    starts = np.flatnonzero(good)
    cover = np.zeros(n + 1, dtype=np.int64)
    np.add.at(cover, starts, 1)
    np.add.at(cover, starts + hold, -1)
    return np.cumsum(cover[:n]) > 0


def synthesize_clutch_states(trace: dict, cfg: dict, dt_s: float) -> dict[str, Any]:
    """The clutch states a log can only approximate, for shift_metrics' t_end rule.

    ``cl{k}_locked`` (1/0): clutch k is locked where its input shaft runs at engine speed, held,
    with the capacity to hold it: at every sample of a ``LOCK_HOLD_S`` window in which each
    ``|engine - shaft k|`` is within ``LOCK_SLIP_RPM``, the window's mean slip within
    ``LOCK_MEAN_SLIP_RPM`` and ``cl{k}_capacity_est_nm`` at least ``LOCK_MIN_CAPACITY_NM``.
    The per-sample bound covers the sensors (2 rpm noise on each speed, 0.25 rpm LSB) and the
    engine-vs-drum oscillation of the torsional damper that lock-up excites (up to about 15 rpm),
    which a locked clutch averages out; the mean bound rejects a clutch still slipping slowly
    towards lock-up, whose slip keeps its sign; the capacity bound rejects a shaft that merely
    passes engine speed with its clutch (nearly) open, as in a power-off upshift, where the engine
    falls to the oncoming shaft before that clutch closes. NaN speeds count as not locked; without
    roller positions the capacity bound is dropped. The bounds were chosen on 27 `tcu sim` runs
    (9 scenarios, 3 noise seeds, μ × 0.75): 313 shifts and 52 launches, t_end within 30 ms of
    the plant's lock for all but two WLTC upshifts where the plant locks for a single sample
    and slips again. What no speed sensor resolves is the 10-20 ms before lock-up where the true
    slip is a few rpm: these t_ends come out one or two samples early.

    ``cl{k}_capacity_est_nm``: the clutch model's capacity at the measured roller position,
    ``mu_nominal * MuCorrection{k} * K_k(roller)`` (the TCU's learned correction from
    TCU_TIMING, 1.0 where that is missing). A clutch cannot carry more than its capacity and
    carries exactly that while it slips, which an off-going clutch does when it is released, so
    shift_metrics' "off-going torque below 2 Nm" uses it in place of the true torque.

    Columns are added only where their inputs are in the log (any finite sample); without them
    shift_metrics falls back to ``t_end = t_leave``. Returns what was synthesized."""
    n = len(trace["t_s"])
    made: dict[str, Any] = {}
    geo = geometries_from_config(cfg["clutch"])
    mu_nominal = cfg["clutch"]["mu_nominal"]
    caps: dict[int, np.ndarray] = {}
    for k in (1, 2):
        x = trace.get(f"cl{k}_roller_mm")
        if x is None or not np.isfinite(x).any():
            caps = {}
            break
        cmap = ClutchMap(geo[k - 1])
        kk = np.interp(np.clip(x, 0.0, None), cmap.roller_mm, cmap.k_nm)
        corr = trace.get(f"mu_corr{k}")
        corr = np.ones(n) if corr is None else np.where(np.isfinite(corr), corr, 1.0)
        caps[k] = np.where(np.isfinite(x), mu_nominal * corr * kk, np.nan)
    for k, cap in caps.items():
        trace[f"cl{k}_capacity_est_nm"] = cap
    if caps:
        made["capacity"] = "mu_nominal * mu_corr * K(roller)"

    eng = trace.get("engine_speed_rpm")
    shafts = [trace.get(f"shaft{k}_speed_rpm") for k in (1, 2)]
    if eng is None or any(sh is None or not np.isfinite(eng - sh).any() for sh in shafts):
        return made
    hold = max(2, int(round(LOCK_HOLD_S / dt_s)))
    for k in (1, 2):
        can_hold = None
        if k in caps:
            with np.errstate(invalid="ignore"):
                can_hold = ~(caps[k] < LOCK_MIN_CAPACITY_NM)  # NaN capacity: no objection
        locked = _lock_from_slip(eng - shafts[k - 1], hold, can_hold)
        trace[f"cl{k}_locked"] = locked.astype(float)
    made["locked"] = {
        "from": "engine_speed_rpm - shaft*_speed_rpm" + (", cl*_capacity_est_nm" if caps else ""),
        "slip_rpm": LOCK_SLIP_RPM,
        "mean_slip_rpm": LOCK_MEAN_SLIP_RPM,
        "hold_s": hold * dt_s,
    }
    return made


def _rms_diff(a: np.ndarray, b: np.ndarray) -> dict[str, Any]:
    ok = np.isfinite(a) & np.isfinite(b) & ((np.abs(a) > 5.0) | (np.abs(b) > 5.0))
    if not ok.any():
        return {"rms_diff_nm": None, "max_abs_diff_nm": None, "samples": 0}
    d = a[ok] - b[ok]
    return {
        "rms_diff_nm": float(np.sqrt(np.mean(d * d))),
        "max_abs_diff_nm": float(np.max(np.abs(d))),
        "samples": int(ok.sum()),
    }


def _vs_tcu_estimate(trace: dict, decoded: DecodedLog) -> dict[str, Any]:
    """This analysis' estimate against the TCU's own (TCU_ESTIMATES), at the frames' instants:
    each frame against the last sample at or before it."""
    t = decoded.t.get("TCU_ESTIMATES")
    out = {}
    for c, sig in (("cl1", "Cl1TorqueEst"), ("cl2", "Cl2TorqueEst")):
        if t is None or not len(t):
            out[c] = _rms_diff(np.zeros(0), np.zeros(0))
            continue
        idx = np.searchsorted(trace["t_s"], t + _EPS, side="right") - 1
        ok = idx >= 0
        ours = trace[f"{c}_torque_est_nm"][idx[ok]]
        out[c] = _rms_diff(ours, decoded.values["TCU_ESTIMATES"][sig][ok])
    return out


def clean_json(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): clean_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean_json(v) for v in obj]
    if isinstance(obj, np.generic):
        return clean_json(obj.item())
    if isinstance(obj, np.ndarray):
        return clean_json(obj.tolist())
    return obj


def write_trace_csv(trace: dict[str, np.ndarray], path: str | Path) -> None:
    cols = [c for c in TRACE_COLUMNS if c in trace]
    data = np.column_stack([trace[c] for c in cols]) if cols else np.zeros((0, 0))
    np.savetxt(path, data, fmt="%.6g", delimiter=",", header=",".join(cols), comments="")


def analyze_log(
    path: str | Path,
    cfg: dict,
    out_dir: str | Path | None = None,
    dt_s: float = 0.01,
    plots: bool = True,
    codec: FrameCodec | None = None,
) -> AnalysisResult:
    """Trace, metrics and (with ``out_dir``) report.json, trace.csv and plots/ of a log."""
    from tcu.analysis.shift_metrics import compute_report

    codec = codec or FrameCodec()
    stats = LogReadStats()
    decoded = decode_log(path, codec, stats)
    if not decoded.t:
        raise ValueError(f"{path}: no frames of the DBC's messages in the log")
    trace = sample_trace(decoded, codec, dt_s)
    est_stats = estimate_clutch_torque(trace, cfg, dt_s)
    synthesized = synthesize_clutch_states(trace, cfg, dt_s)
    metrics = (
        compute_report(trace)
        if len(trace["t_s"]) > 2
        else {"launches": [], "shifts": [], "estimator": {}, "summary": {}}
    )
    report: dict[str, Any] = {
        "log": str(path),
        "input": stats.summary(),
        "e2e": decoded.e2e,
        "log_start_timestamp_s": decoded.t0,
        "duration_s": decoded.duration_s,
        "sample_period_s": dt_s,
        "samples": int(len(trace["t_s"])),
        "columns": {c: f"{m}.{s}" for c, (m, s) in TRACE_SIGNALS.items()},
        "launches": metrics["launches"],
        "shifts": metrics["shifts"],
        "summary": metrics.get("summary", {}),
        "estimator": {**est_stats, "vs_tcu_estimate": _vs_tcu_estimate(trace, decoded)},
        "synthesized": synthesized,
        "metrics_report": metrics,
    }
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        write_trace_csv(trace, out / "trace.csv")
        if plots:
            from tcu.analysis.run_plots import write_plots

            report["plots"] = [str(p) for p in write_plots(trace, metrics, out / "plots")]
        (out / "report.json").write_text(json.dumps(clean_json(report), indent=2) + "\n")
    return AnalysisResult(trace, report)


def summary_lines(report: dict[str, Any]) -> list[str]:
    inp = report["input"]
    lines = [
        f"analyzed {report['duration_s']:.2f} s of {report['log']}: {inp['frames_read']} frames, "
        f"{report['samples']} samples every {report['sample_period_s'] * 1000:g} ms"
    ]
    skipped = {k: v for k, v in inp["skipped"].items() if v}
    bad = {m: c for m, c in report["e2e"].items() if c["dlc"] or c["crc"]}
    if skipped:
        text = ", ".join(f"{v} {k}" for k, v in skipped.items())
        if inp["corrupted_lines"]:
            text += " (corrupted lines: " + ", ".join(
                str(n) for n, _ in inp["corrupted_lines"][:10]
            )
            text += " ...)" if len(inp["corrupted_lines"]) > 10 else ")"
        lines.append("log reader: " + text)
    if bad:
        lines.append(
            "dropped (E2E): "
            + ", ".join(f"{m} {c['dlc']} dlc / {c['crc']} crc" for m, c in bad.items())
        )
    for la in report["launches"]:
        lines.append(f"  launch  t={la['t_start']:.2f} s  {la['duration_s']:.2f} s")
    for s in report["shifts"]:
        lines.append(
            f"  shift {s['from']}->{s['to']} {s['type']}  t={s['t_start']:.2f} s  "
            f"{s['duration_s']:.2f} s"
        )
    vs = report["estimator"]["vs_tcu_estimate"]
    parts = []
    for c in ("cl1", "cl2"):
        r = vs[c]["rms_diff_nm"]
        parts.append(f"{c} {'-' if r is None else f'{r:.1f}'} Nm")
    lines.append("clutch torque estimate vs the TCU's own (rms): " + ", ".join(parts))
    return lines
