"""Replay a recorded CAN log into a fresh TCU in virtual time; compare its frames with the log's.

The plant-side frames of the log (messages the DBC says PLANT sends) are fed, in file order
and with their recorded timestamps, into a new :class:`tcu.controller.Controller`, exactly as
the lockstep runner (``plant_sim/lockstep_runner.py``) drives it: at every TCU cycle instant
``t`` all plant frames received so far are fed to :class:`tcu.can_inputs.CanInputs`, the
controller steps, and the TCU frames that are due are built by
:class:`tcu.network.periodic_sender.PeriodicSender` (counter and CRC included) and stamped ``t``.

TCU cycle instants (``cycle_source``):

- ``log``: the timestamps of the TCU frames recorded in the log (the TCU that made the log
  stepped there). A gap longer than 1.5 cycles between two of them (a cycle that sent nothing,
  e.g. with ``tcu.cycle_ms=5``) gets the missing instants ``last + cycle`` inserted; those feed
  only the plant frames stamped at or before them.
- ``grid``: ``k · tcu.cycle_ms`` from the log's first frame (for logs without TCU frames).
- ``auto`` (default): ``log`` if a TCU frame appears in the first second of the log, else
  ``grid``.

Times are relative to the log's first TCU frame (where the recording TCU's schedule started:
every periodic message is due at its first step), or to its first frame in ``grid`` mode;
plant frames before that origin get negative times. A relative timestamp within 0.5 µs of a multiple
of ``time_grid_s`` (default: the simulator's ``plant.step_ms``) is taken as exactly
``k · time_grid_s``, which is how the simulator computes its time, so a ``tcu sim`` log is
reproduced bit for bit (its candump timestamps are rounded to the microsecond).

The replayed frames are then matched to the recorded ones per message (same time within half a
period) and compared signal by signal with a tolerance per signal (default 0 for integer and
enum signals, one raw LSB for scaled ones; COUNTER and CRC, and the wall-clock statistics in
TCU_TIMING, are not compared unless ``compare_all``; whole-frame byte equality is counted
regardless). A recorded frame whose length is not the DBC's (a damaged line, a frame cut
short) is not compared: it is counted as ``recorded_dlc_mismatch`` and its replayed partner is
neither compared nor extra. Replayed frames at or after the log's last TCU frame that have no
recorded partner are counted as ``after_log_end``, not as extra: the recording stopped inside
that cycle (a log cut short, candump stopped), so what it would have held is not known.
"""

from __future__ import annotations

import fnmatch
import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tcu.can_inputs import CanInputs
from tcu.can_outputs import output_signals
from tcu.controller import Controller
from tcu.logs.log_reader import LogFrame, LogReadStats, read_log
from tcu.network.candump_log import CandumpWriter
from tcu.network.frame_codec import COUNTER_SIGNAL, CRC_SIGNAL, FrameCodec, MessageCodec
from tcu.network.periodic_sender import PeriodicSender
from tcu.replay.frame_table import decode_signal, nominal_tolerance

#: Signals a replay cannot reproduce: wall-clock statistics of a live TCU's cyclic executive.
NONDETERMINISTIC_SIGNALS = (
    "TCU_TIMING.Overruns",
    "TCU_TIMING.LatenessP99",
    "TCU_TIMING.ComputeP99",
)
AUTO_PROBE_S = 1.0  # auto cycle source: a TCU frame must appear within this of the first frame
SNAP_S = 5e-7  # timestamps this close to the time grid are snapped onto it
_EPS = 1e-9


@dataclass
class ReplayOptions:
    cycle_source: str = "auto"  # "auto" | "log" | "grid"
    tolerances: dict[str, float] = field(default_factory=dict)  # pattern -> physical tolerance
    compare_all: bool = False  # also COUNTER, CRC and the TCU_TIMING wall-clock statistics
    time_grid_s: float | None = None  # None: cfg plant.step_ms; 0: no snapping
    channel: str | None = None  # candump channel of tcu.log (default: the log's TCU channel)


@dataclass
class ReplayResult:
    report: dict[str, Any]
    replayed: list[tuple[float, int, bytes]]  # relative time, id, data
    recorded: list[tuple[float, int, bytes]]


def signal_key(msg: MessageCodec, signal: str) -> str:
    return f"{msg.name}.{signal}"


def parse_tolerances(items: list[str] | None) -> dict[str, float]:
    """``SIGNAL=VALUE`` items (SIGNAL: ``Cl1RollerCmd``, ``TCU_ACTUATOR_CMD.Cl1RollerCmd`` or
    a glob such as ``TCU_ESTIMATES.*``) to a dict; ValueError with a one-line message."""
    out: dict[str, float] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ValueError(f"--tolerance {item!r}: expected SIGNAL=VALUE")
        try:
            v = float(value)
        except ValueError:
            raise ValueError(f"--tolerance {item!r}: {value!r} is not a number") from None
        if not math.isfinite(v) or v < 0:
            raise ValueError(f"--tolerance {item!r}: the tolerance must be finite and >= 0")
        out[name] = v
    return out


def resolve_tolerances(
    codec: FrameCodec, patterns: dict[str, float], compare_all: bool
) -> tuple[dict[str, float], list[str]]:
    """Tolerance of every compared TCU signal (``MSG.Signal`` -> value) and the ignored ones."""
    tol: dict[str, float] = {}
    ignored: list[str] = []
    for m in codec.sent_by("TCU"):
        for s in m.signals:
            key = signal_key(m, s.name)
            if not compare_all and (
                s.name in (COUNTER_SIGNAL, CRC_SIGNAL) or key in NONDETERMINISTIC_SIGNALS
            ):
                ignored.append(key)
                continue
            tol[key] = nominal_tolerance(s)
    for pattern, value in patterns.items():
        hits = [k for k in tol if fnmatch.fnmatchcase(k, pattern)]
        if not hits and "." not in pattern:
            hits = [k for k in tol if fnmatch.fnmatchcase(k.split(".", 1)[1], pattern)]
        if not hits:
            raise ValueError(
                f"--tolerance {pattern}={value:g}: no compared TCU signal matches {pattern!r} "
                "(use SIGNAL or MESSAGE.SIGNAL as in the DBC)"
            )
        for k in hits:
            tol[k] = value
    return tol, ignored


def _snapper(grid_s: float):
    if not grid_s or grid_s <= 0:
        return lambda x: x

    def snap(x: float) -> float:
        k = round(x / grid_s)
        y = k * grid_s
        return y if abs(y - x) < SNAP_S else x

    return snap


class _TcuUnderReplay:
    """A fresh TCU and the state the lockstep runner keeps around it."""

    def __init__(self, cfg: dict, codec: FrameCodec, channel: str, writer, t0: float):
        self.controller = Controller(cfg)
        self.inputs = CanInputs(codec)
        self.tx = PeriodicSender(codec, "TCU", channel)
        self.writer = writer
        self.t0 = t0
        self.pending: list[tuple[int, bytes, float]] = []
        self.replayed: list[tuple[float, int, bytes]] = []
        self.cycles = 0
        self.plant_frames_fed = 0

    def step(self, t: float, feed_until: float | None = None) -> None:
        feed = self.inputs.feed
        pending = self.pending
        if feed_until is None:
            n = len(pending)
        else:
            n = 0
            while n < len(pending) and pending[n][2] <= feed_until + _EPS:
                n += 1
        for fid, data, tf in pending[:n]:
            feed(fid, data, tf)
        del pending[:n]
        self.plant_frames_fed += n
        out = self.controller.step(self.inputs.inputs(t), t)
        self.cycles += 1
        for msg in self.tx.due(t, output_signals(out)):
            data = bytes(msg.data)
            self.replayed.append((t, msg.arbitration_id, data))
            if self.writer is not None:
                self.writer.write(t + self.t0, msg.arbitration_id, data)


def _buffer_head(
    frames: Iterator[LogFrame], tcu_ids: set[int], limit_s: float | None
) -> tuple[list[LogFrame], LogFrame | None]:
    """Frames up to the first TCU frame (returned too), or up to ``limit_s`` after the first
    frame without one (None; ``limit_s`` None: the whole log)."""
    buf: list[LogFrame] = []
    t_first = None
    for f in frames:
        buf.append(f)
        if t_first is None:
            t_first = f.timestamp_s
        if f.arbitration_id in tcu_ids:
            return buf, f
        if limit_s is not None and f.timestamp_s - t_first > limit_s:
            return buf, None
    return buf, None


def replay_log(
    path: str | Path,
    cfg: dict,
    out_dir: str | Path | None = None,
    options: ReplayOptions | None = None,
    codec: FrameCodec | None = None,
) -> ReplayResult:
    """Replay ``path`` into a fresh TCU; write ``out_dir/tcu.log`` (when given) and return the
    comparison report (``tcu replay`` writes it as ``report.json``)."""
    opts = options or ReplayOptions()
    if opts.cycle_source not in ("auto", "log", "grid"):
        raise ValueError(f"cycle source must be auto, log or grid, not {opts.cycle_source!r}")
    codec = codec or FrameCodec()
    tolerances, ignored = resolve_tolerances(codec, opts.tolerances, opts.compare_all)
    plant_ids = {m.frame_id for m in codec.sent_by("PLANT")}
    tcu_msgs = {m.frame_id: m for m in codec.sent_by("TCU")}
    tcu_ids = set(tcu_msgs)
    cycle = cfg["tcu"]["cycle_ms"] / 1000.0
    grid = opts.time_grid_s
    if grid is None:
        grid = cfg.get("plant", {}).get("step_ms", 0.0) / 1000.0
    snap = _snapper(grid)

    stats = LogReadStats()
    frames = iter(read_log(path, known_ids=set(codec.by_id), stats=stats))
    mode = opts.cycle_source
    if mode == "grid":
        first = next(frames, None)
        head, first_tcu = ([first] if first is not None else []), None
    else:
        head, first_tcu = _buffer_head(frames, tcu_ids, AUTO_PROBE_S if mode == "auto" else None)
        if mode == "log" and first_tcu is None and head:
            raise ValueError(f"{path}: no TCU frames in the log (use --cycles grid)")
        mode = "log" if first_tcu is not None else "grid"
    stream = itertools.chain(head, frames)
    if not head:
        raise ValueError(f"{path}: no frames of the DBC's messages in the log")
    # t = 0: the first TCU frame (where the recording TCU's schedule started), else the first
    # frame. Plant frames before it get negative times.
    t0 = first_tcu.timestamp_s if first_tcu is not None else head[0].timestamp_s
    channel = opts.channel
    if channel is None:
        channel = (first_tcu.channel if first_tcu is not None else None) or (
            head[0].channel or "vcan0"
        )

    writer = None
    if out_dir:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        writer = CandumpWriter(Path(out_dir) / "tcu.log", channel=channel)
    tcu = _TcuUnderReplay(cfg, codec, channel, writer, t0)
    recorded: list[tuple[float, int, bytes]] = []
    recorded_lines: list[int] = []
    other_frames = 0
    last_t = 0.0
    try:
        if mode == "log":
            last_cycle: float | None = None
            for f in stream:
                t = snap(f.timestamp_s - t0)
                fid = f.arbitration_id
                last_t = max(last_t, t)
                if fid in tcu_ids:
                    if last_cycle is None or t > last_cycle + _EPS:
                        if last_cycle is not None:
                            nxt = snap(last_cycle + cycle)
                            while t - nxt > 0.5 * cycle:  # cycles that sent nothing
                                tcu.step(nxt, feed_until=nxt)
                                nxt = snap(nxt + cycle)
                        tcu.step(t)
                        last_cycle = t
                    recorded.append((t, fid, f.data))
                    recorded_lines.append(f.line_no if f.line_no is not None else -1)
                elif fid in plant_ids:
                    tcu.pending.append((fid, f.data, t))
                else:
                    other_frames += 1
        else:
            k = 0
            t_next = 0.0
            for f in stream:
                t = snap(f.timestamp_s - t0)
                fid = f.arbitration_id
                last_t = max(last_t, t)
                while t_next < t - _EPS:
                    tcu.step(t_next)
                    k += 1
                    t_next = snap(k * cycle)
                if fid in plant_ids:
                    tcu.pending.append((fid, f.data, t))
                elif fid in tcu_ids:
                    recorded.append((t, fid, f.data))
                    recorded_lines.append(f.line_no if f.line_no is not None else -1)
                else:
                    other_frames += 1
            while t_next <= last_t + _EPS:
                tcu.step(t_next)
                k += 1
                t_next = snap(k * cycle)
    finally:
        if writer is not None:
            writer.stop()

    comparison = compare_frames(codec, recorded, tcu.replayed, tolerances, cycle, recorded_lines)
    report = {
        "log": str(path),
        "input": stats.summary(),
        "cycle_source": mode,
        "cycle_s": cycle,
        "time_grid_s": grid,
        "log_start_timestamp_s": head[0].timestamp_s,
        "time_origin_s": t0,
        "log_duration_s": last_t + t0 - head[0].timestamp_s,
        "tcu_cycles": tcu.cycles,
        "plant_frames_fed": tcu.plant_frames_fed,
        "plant_frames_not_fed": len(tcu.pending),
        "plant_e2e": tcu.inputs.e2e_counts(),
        "other_frames": other_frames,
        "tolerances": tolerances,
        "ignored_signals": ignored,
        **comparison,
    }
    if out_dir:
        report["tcu_log"] = str(Path(out_dir) / "tcu.log")
    return ReplayResult(report, tcu.replayed, recorded)


def _match(rec_t: np.ndarray, rep_t: np.ndarray, window: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (i_rec, i_rep) of frames within ``window`` of each other, both in time order."""
    i = j = 0
    ri: list[int] = []
    pj: list[int] = []
    n, m = len(rec_t), len(rep_t)
    while i < n and j < m:
        d = rep_t[j] - rec_t[i]
        if abs(d) <= window:
            ri.append(i)
            pj.append(j)
            i += 1
            j += 1
        elif d < 0:
            j += 1
        else:
            i += 1
    return np.asarray(ri, dtype=np.int64), np.asarray(pj, dtype=np.int64)


def _words(frames: list[tuple[float, int, bytes]]) -> np.ndarray:
    return np.asarray([int.from_bytes(d[:8], "little") for _, _, d in frames], dtype=np.uint64)


def _num(x: float) -> float | int:
    x = float(x)
    return int(x) if x.is_integer() and abs(x) < 1e15 else round(x, 9)


def compare_frames(
    codec: FrameCodec,
    recorded: list[tuple[float, int, bytes]],
    replayed: list[tuple[float, int, bytes]],
    tolerances: dict[str, float],
    cycle_s: float,
    recorded_lines: list[int] | None = None,
) -> dict[str, Any]:
    """Signal-by-signal comparison of replayed TCU frames with recorded ones.

    Recorded frames whose length differs from the DBC's are paired but not compared
    (``recorded_dlc_mismatch``); unpaired replayed frames at or after the last recorded TCU
    frame are ``after_log_end``, not ``extra_in_replay``.
    """
    rec_by: dict[int, list[int]] = {}
    rep_by: dict[int, list[int]] = {}
    for i, (_, fid, _) in enumerate(recorded):
        rec_by.setdefault(fid, []).append(i)
    for i, (_, fid, _) in enumerate(replayed):
        rep_by.setdefault(fid, []).append(i)
    lines = recorded_lines or [-1] * len(recorded)
    messages: dict[str, Any] = {}
    signals: dict[str, Any] = {}
    firsts: list[tuple[float, int, int, dict]] = []
    totals = dict.fromkeys(
        (
            "recorded",
            "replayed",
            "matched",
            "identical",
            "missing_in_replay",
            "extra_in_replay",
            "recorded_dlc_mismatch",
            "after_log_end",
        ),
        0,
    )
    t_log_end = max((t for t, _, _ in recorded), default=None)
    order = {m.frame_id: k for k, m in enumerate(codec.sent_by("TCU"))}
    for m in codec.sent_by("TCU"):
        fid = m.frame_id
        rec = [recorded[i] for i in rec_by.get(fid, [])]
        rep = [replayed[i] for i in rep_by.get(fid, [])]
        rec_lines = np.asarray([lines[i] for i in rec_by.get(fid, [])], dtype=np.int64)
        rec_t = np.asarray([t for t, _, _ in rec], dtype=float)
        rep_t = np.asarray([t for t, _, _ in rep], dtype=float)
        period = m.cycle_time_s or cycle_s
        window = 0.5 * min(period, cycle_s) if cycle_s > 0 else 0.5 * period
        if len(rec_t) > 1 and np.any(np.diff(rec_t) < 0):
            o = np.argsort(rec_t, kind="stable")
            rec = [rec[k] for k in o]
            rec_t = rec_t[o]
            rec_lines = rec_lines[o]
        ri_all, pj_all = _match(rec_t, rep_t, window)
        rec_ok = np.asarray([len(d) == m.dlc for _, _, d in rec], dtype=bool)
        keep = rec_ok[ri_all] if len(ri_all) else np.zeros(0, dtype=bool)
        ri, pj = ri_all[keep], pj_all[keep]  # the pairs compared
        dlc_mismatch = int(np.count_nonzero(~rec_ok))
        rec_free = np.ones(len(rec), dtype=bool)
        rec_free[ri_all] = False
        rec_free &= rec_ok  # a damaged recorded frame is never "missing in replay"
        rep_free = np.ones(len(rep), dtype=bool)
        rep_free[pj_all] = False
        after_end = rep_free & (rep_t >= (np.inf if t_log_end is None else t_log_end - _EPS))
        rep_free &= ~after_end
        rw = _words(rec)[ri] if len(ri) else np.zeros(0, dtype=np.uint64)
        pw = _words(rep)[pj] if len(pj) else np.zeros(0, dtype=np.uint64)
        same_len = np.asarray(
            [len(rec[a][2]) == len(rep[b][2]) for a, b in zip(ri, pj, strict=True)], dtype=bool
        )
        identical = int(np.count_nonzero((rw == pw) & same_len)) if len(ri) else 0
        t_match = rec_t[ri] if len(ri) else np.zeros(0)
        msg_first = None
        for k, s in enumerate(m.signals):
            key = signal_key(m, s.name)
            if key not in tolerances:
                continue
            tol = tolerances[key]
            a = decode_signal(rw, s)
            b = decode_signal(pw, s)
            diff = np.abs(b - a)
            over = diff > tol + 1e-9 * np.maximum(1.0, np.abs(a))
            n_over = int(np.count_nonzero(over))
            entry: dict[str, Any] = {
                "compared": int(len(a)),
                "diverged": n_over,
                "max_abs_diff": _num(diff.max()) if len(diff) else None,
                "tolerance": tol,
                "unit": s.unit,
                "first_divergence": None,
            }
            if n_over:
                x = int(np.argmax(over))
                first = {
                    "t_s": float(t_match[x]),
                    "message": m.name,
                    "signal": s.name,
                    "recorded": _num(a[x]),
                    "replayed": _num(b[x]),
                    "diff": _num(b[x] - a[x]),
                    "tolerance": tol,
                    "unit": s.unit,
                    "log_line": int(rec_lines[ri[x]]) if rec_lines[ri[x]] >= 0 else None,
                }
                entry["first_divergence"] = first
                firsts.append((first["t_s"], order[fid], k, first))
                if msg_first is None or first["t_s"] < msg_first["t_s"]:
                    msg_first = first
            signals[key] = entry
        messages[m.name] = {
            "recorded": len(rec),
            "replayed": len(rep),
            "matched": int(len(ri)),
            "identical": identical,
            "missing_in_replay": int(np.count_nonzero(rec_free)),
            "extra_in_replay": int(np.count_nonzero(rep_free)),
            "recorded_dlc_mismatch": dlc_mismatch,
            "after_log_end": int(np.count_nonzero(after_end)),
            "first_divergence": msg_first,
            "first_missing_t_s": float(rec_t[np.argmax(rec_free)]) if rec_free.any() else None,
            "first_extra_t_s": float(rep_t[np.argmax(rep_free)]) if rep_free.any() else None,
            "recorded_dlc_mismatch_lines": [int(x) for x in rec_lines[~rec_ok][:10] if x >= 0],
        }
        for key in totals:
            totals[key] += messages[m.name][key]
    firsts.sort(key=lambda f: (f[0], f[1], f[2]))
    diverged = any(e["diverged"] for e in signals.values())
    bit_exact = (
        totals["identical"] == totals["matched"] > 0
        and totals["missing_in_replay"] == totals["extra_in_replay"] == 0
    )
    unmatched = totals["missing_in_replay"] + totals["extra_in_replay"]
    if bit_exact:
        result = "identical"
    elif diverged:
        result = "diverged"
    elif unmatched and totals["recorded"]:
        result = "frames_unmatched"
    elif totals["matched"]:
        result = "within_tolerance"
    else:
        result = "no_tcu_frames"
    times = [
        (t, name, kind)
        for name, e in messages.items()
        for kind, t in (("missing", e["first_missing_t_s"]), ("extra", e["first_extra_t_s"]))
        if t is not None
    ]
    first_unmatched = None
    if times and totals["recorded"]:
        t, name, kind = min(times)
        first_unmatched = {"t_s": t, "message": name, "kind": f"{kind}_in_replay"}
    return {
        "result": result,
        "bit_exact": bit_exact,
        "first_unmatched_frame": first_unmatched,
        "tcu_frames": totals,
        "first_divergence": firsts[0][3] if firsts else None,
        "messages": messages,
        "signals": signals,
    }


def summary_lines(report: dict[str, Any]) -> list[str]:
    """Human-readable summary of a replay report."""
    tf = report["tcu_frames"]
    inp = report["input"]
    src = {
        "log": "cycle instants from the log's TCU frames",
        "grid": f"cycle instants every {report['cycle_s'] * 1000:g} ms from the first frame",
    }[report["cycle_source"]]
    lines = [
        f"replayed {report['log_duration_s']:.2f} s of {report['log']}: "
        f"{report['tcu_cycles']} TCU cycles ({src}), {report['plant_frames_fed']} plant frames fed",
    ]
    skipped = {k: v for k, v in inp["skipped"].items() if v}
    if skipped:
        lines.append(
            "log reader: "
            + ", ".join(f"{v} {k}" for k, v in skipped.items())
            + (
                " (corrupted lines: "
                + ", ".join(str(n) for n, _ in inp["corrupted_lines"][:10])
                + (" ..." if len(inp["corrupted_lines"]) > 10 else "")
                + ")"
                if inp["corrupted_lines"]
                else ""
            )
        )
    lines.append(
        f"TCU frames: {tf['recorded']} recorded, {tf['replayed']} replayed, {tf['matched']} "
        f"matched, {tf['identical']} bit-identical, {tf['missing_in_replay']} missing in replay, "
        f"{tf['extra_in_replay']} extra in replay"
    )
    if tf.get("recorded_dlc_mismatch"):
        where = [n for e in report["messages"].values() for n in e["recorded_dlc_mismatch_lines"]]
        lines.append(
            f"  {tf['recorded_dlc_mismatch']} recorded TCU frame(s) with a length other than the "
            "DBC's not compared"
            + (f" (lines {', '.join(str(n) for n in sorted(where)[:10])})" if where else "")
        )
    if tf.get("after_log_end"):
        lines.append(
            f"  {tf['after_log_end']} replayed frame(s) at the log's last TCU cycle not in the log "
            "(the recording stopped inside that cycle): not counted as extra"
        )
    back = inp.get("timestamps_back") or {}
    if back.get("glitch") or back.get("step"):
        lines.append(
            f"  time stamps going back: {back['glitch']} single frame(s) held at the previous "
            f"time, {back['step']} clock step(s) back shifted to continue "
            f"(max {back['max_back_s']:g} s back)"
        )
    result = report["result"]
    if result == "identical":
        lines.append("result: IDENTICAL - every TCU frame reproduced bit for bit")
    elif result == "within_tolerance":
        lines.append("result: WITHIN TOLERANCE - every compared signal within its tolerance")
    elif result == "no_tcu_frames":
        lines.append("result: NO TCU FRAMES in the log to compare with (tcu.log written)")
    elif result == "frames_unmatched":
        u = report["first_unmatched_frame"]
        lines.append(
            "result: FRAMES DIFFER - every matched signal within tolerance, but the first "
            f"unmatched frame is {u['message']} at t = {u['t_s']:.3f} s ({u['kind']})"
        )
    else:
        d = report["first_divergence"]
        lines.append(
            f"result: DIVERGED - first at t = {d['t_s']:.3f} s: {d['message']}.{d['signal']} "
            f"recorded {d['recorded']:g} vs replayed {d['replayed']:g} {d['unit']}".rstrip()
            + f" (tolerance {d['tolerance']:g})"
        )
        rows = [(k, e) for k, e in report["signals"].items() if e["diverged"]]
        rows.sort(key=lambda r: r[1]["first_divergence"]["t_s"])
        w = max(len(k) for k, _ in rows)
        lines.append(f"  {'signal'.ljust(w)}  diverged/compared  max |diff|  tolerance  first t_s")
        for k, e in rows:
            lines.append(
                f"  {k.ljust(w)}  {e['diverged']:>8}/{e['compared']:<8}  "
                f"{e['max_abs_diff']:>10g}  {e['tolerance']:>9g}  "
                f"{e['first_divergence']['t_s']:9.3f}"
            )
    return lines
