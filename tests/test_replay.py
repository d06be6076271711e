"""`tcu replay`, `tcu analyze` and `tcu play` on logs of a short `tcu sim` run."""

from __future__ import annotations

import csv
import json
import random
import subprocess
import sys
import time
import uuid
from pathlib import Path

import can
import numpy as np
import pytest

from tcu.analysis.shift_metrics import compute_report, estimator_error
from tcu.cli import main
from tcu.config import load_config
from tcu.logs.log_reader import read_log
from tcu.network.frame_codec import FrameCodec
from tcu.replay.frame_table import FrameTable, decode_message, e2e_ok
from tcu.replay.log_analysis import analyze_log
from tcu.replay.log_player import play_log
from tcu.replay.log_replay import ReplayOptions, replay_log

CODEC = FrameCodec()
TCU_IDS = {m.frame_id for m in CODEC.sent_by("TCU")}


def _read_trace(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    head, body = rows[0], np.asarray(rows[1:], dtype=float)
    return {h: body[:, i] for i, h in enumerate(head)}


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory):
    from plant_sim.lockstep_runner import LockstepRunner
    from plant_sim.scenario import load_scenario

    d = tmp_path_factory.mktemp("simlog")
    LockstepRunner(
        load_config(), load_scenario("wot"), bus_log=d / "bus.log", trace_csv=d / "trace.csv"
    ).run(12.0)
    trace = _read_trace(d / "trace.csv")
    return d / "bus.log", trace, compute_report(trace)


def _tcu_lines(path: Path) -> list[str]:
    return [ln for ln in path.read_text().splitlines() if int(ln.split()[2][:3], 16) in TCU_IDS]


# --------------------------------------------------------------------------- replay


# In-process (not a subprocess), so that the replaying TCU is the very code that recorded
# the log even while the controller's source is being edited.


def test_replay_reproduces_the_sim_tcu_frames_bit_for_bit(sim_log, tmp_path, capsys):
    log, _, _ = sim_log
    out = tmp_path / "rp"
    assert main(["replay", str(log), "--out", str(out)]) == 0
    assert "IDENTICAL" in capsys.readouterr().out
    recorded = _tcu_lines(log)
    assert len(recorded) > 4000
    assert (out / "tcu.log").read_text().splitlines() == recorded
    rep = json.loads((out / "report.json").read_text())
    assert rep["bit_exact"] is True and rep["result"] == "identical"
    assert rep["first_divergence"] is None
    assert rep["cycle_source"] == "log"
    assert rep["tcu_cycles"] == 1200
    tf = rep["tcu_frames"]
    assert tf["recorded"] == tf["replayed"] == tf["identical"] == len(recorded)
    assert all(e["diverged"] == 0 for e in rep["signals"].values())
    assert rep["input"]["frames_read"] == len(log.read_text().splitlines())


def test_replay_on_a_time_grid_also_reproduces_the_sim(sim_log):
    log, _, _ = sim_log
    res = replay_log(log, load_config(), options=ReplayOptions(cycle_source="grid"))
    assert res.report["cycle_source"] == "grid"
    assert res.report["bit_exact"], res.report["first_divergence"]


def test_replay_of_a_log_with_absolute_timestamps_is_still_bit_exact(sim_log, tmp_path):
    log, _, _ = sim_log
    t_abs = 1_765_600_000.0
    shifted = tmp_path / "abs.log"
    with open(shifted, "w") as f:
        for ln in log.read_text().splitlines():
            ts, _, frame = ln.split()
            f.write(f"({float(ts[1:-1]) + t_abs:.6f}) can0 {frame}\n")
    res = replay_log(shifted, load_config(), tmp_path / "rp")
    assert res.report["bit_exact"], res.report["first_divergence"]
    assert res.report["log_start_timestamp_s"] == t_abs
    assert (tmp_path / "rp" / "tcu.log").read_text().splitlines() == _tcu_lines(shifted)


def test_replay_of_a_plant_only_log_regenerates_the_tcu_frames(sim_log, tmp_path):
    log, _, _ = sim_log
    plant_only = tmp_path / "plant.log"
    lines = log.read_text().splitlines()
    plant_only.write_text(
        "\n".join(ln for ln in lines if int(ln.split()[2][:3], 16) not in TCU_IDS) + "\n"
    )
    out = tmp_path / "rp"
    assert main(["replay", str(plant_only), "--out", str(out), "--quiet"]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["cycle_source"] == "grid" and rep["result"] == "no_tcu_frames"
    assert (out / "tcu.log").read_text().splitlines() == _tcu_lines(log)


def test_replay_with_a_tcu_cycle_shorter_than_the_frame_periods(tmp_path):
    """tcu.cycle_ms=5: every other cycle sends nothing, the replay must still step there."""
    from plant_sim.lockstep_runner import LockstepRunner
    from plant_sim.scenario import load_scenario

    cfg = load_config(None, ["tcu.cycle_ms=5"])
    LockstepRunner(cfg, load_scenario("wot"), bus_log=tmp_path / "bus.log").run(6.0)
    for source in ("log", "grid"):
        res = replay_log(
            tmp_path / "bus.log",
            load_config(None, ["tcu.cycle_ms=5"]),
            options=ReplayOptions(cycle_source=source),
        )
        assert res.report["bit_exact"], (source, res.report["first_divergence"])
        assert res.report["tcu_cycles"] >= 1199


def test_replay_with_a_changed_pid_gain_diverges_in_the_roller_command_at_the_first_shift(
    sim_log, tmp_path, capsys
):
    log, _, sim_report = sim_log
    t_shift = sim_report["shifts"][0]["t_start"]
    out = tmp_path / "rp"
    rc = main(["replay", str(log), "--out", str(out), "--set", "tcu.upshift.pid_kp=3.0"])
    assert rc == 0  # a comparison: differences are not an error
    stdout = capsys.readouterr().out
    assert "DIVERGED" in stdout
    rep = json.loads((out / "report.json").read_text())
    assert rep["bit_exact"] is False and rep["result"] == "diverged"
    first = rep["messages"]["TCU_ACTUATOR_CMD"]["first_divergence"]
    assert first["signal"] in ("Cl1RollerCmd", "Cl2RollerCmd")
    assert abs(first["t_s"] - t_shift) <= 0.5, (first, t_shift)
    assert first["recorded"] != first["replayed"]
    assert first["log_line"] > 0
    # before the first shift everything is identical
    overall = rep["first_divergence"]
    assert overall["t_s"] >= t_shift - 1e-9
    cmd = rep["signals"][f"TCU_ACTUATOR_CMD.{first['signal']}"]
    assert cmd["diverged"] > 0 and cmd["max_abs_diff"] > cmd["tolerance"] == 0.02
    assert f"{first['message']}.{first['signal']}" in stdout


def test_replay_tolerances(sim_log):
    log, _, _ = sim_log
    cfg = load_config(None, ["tcu.upshift.pid_kp=3.0"])
    loose = ReplayOptions(tolerances={"TCU_ACTUATOR_CMD.*": 100.0})
    rep = replay_log(log, cfg, options=loose).report
    assert rep["signals"]["TCU_ACTUATOR_CMD.Cl1RollerCmd"]["tolerance"] == 100.0
    assert rep["signals"]["TCU_ACTUATOR_CMD.Cl1RollerCmd"]["diverged"] == 0
    # defaults: 0 for integer/enum signals, one LSB for scaled ones
    assert rep["signals"]["TCU_STATUS.ShiftPhase"]["tolerance"] == 0.0
    assert rep["signals"]["TCU_ESTIMATES.Cl1TorqueEst"]["tolerance"] == 0.25
    assert "TCU_STATUS.CRC" in rep["ignored_signals"]


def test_replay_results_within_tolerance_and_unmatched_frames(sim_log, tmp_path):
    log, _, _ = sim_log
    cfg = load_config(None, ["tcu.upshift.pid_kp=3.0"])
    rep = replay_log(log, cfg, options=ReplayOptions(tolerances={"*": 1e9})).report
    assert rep["result"] == "within_tolerance" and rep["first_divergence"] is None
    # a log that lost one TCU_ESTIMATES frame: the replay has one frame more
    lines = log.read_text().splitlines()
    est = [i for i, ln in enumerate(lines) if ln.split()[2].startswith("310#")]
    drop = est[100]
    t_drop = float(lines[drop].split()[0][1:-1])
    (tmp_path / "lost.log").write_text("\n".join(lines[:drop] + lines[drop + 1 :]) + "\n")
    rep = replay_log(tmp_path / "lost.log", load_config()).report
    assert rep["result"] == "frames_unmatched"
    assert rep["tcu_frames"]["extra_in_replay"] == 1
    assert rep["tcu_frames"]["missing_in_replay"] == 0
    assert rep["first_unmatched_frame"] == {
        "t_s": pytest.approx(t_drop),
        "message": "TCU_ESTIMATES",
        "kind": "extra_in_replay",
    }


@pytest.mark.parametrize(
    "bad", ["NoSuchSignal=1", "Cl1RollerCmd", "Cl1RollerCmd=-1", "Cl1RollerCmd=abc"]
)
def test_replay_bad_tolerance_is_a_one_line_error(sim_log, tmp_path, capsys, bad):
    log, _, _ = sim_log
    rc = main(["replay", str(log), "--out", str(tmp_path / "x"), "--tolerance", bad])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("tcu replay: error: --tolerance") and "\n" not in err


def test_the_commands_are_registered(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "tcu", "replay", str(tmp_path / "none.log")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and "no such file" in proc.stderr
    for cmd in ("replay", "analyze", "play"):
        proc = subprocess.run(
            [sys.executable, "-m", "tcu", cmd, "--help"], capture_output=True, text=True
        )
        assert proc.returncode == 0 and "LOG" in proc.stdout


def test_replay_of_a_missing_or_non_log_file_is_a_one_line_error(tmp_path, capsys):
    assert main(["replay", str(tmp_path / "nope.log"), "--out", str(tmp_path / "o")]) == 2
    (tmp_path / "junk.log").write_text("hello\nworld\n")
    assert main(["replay", str(tmp_path / "junk.log"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "not a CAN log" in err[1]


# --------------------------------------------------------------------------- analyze


@pytest.fixture(scope="module")
def analysis(sim_log, tmp_path_factory):
    log, _, _ = sim_log
    out = tmp_path_factory.mktemp("analyze")
    assert main(["analyze", str(log), "--out", str(out), "--quiet"]) == 0
    return out, json.loads((out / "report.json").read_text()), _read_trace(out / "trace.csv")


def test_analyze_finds_the_same_shifts_as_the_sim_trace(sim_log, analysis):
    _, _, sim_report = sim_log
    out, rep, trace = analysis
    assert (out / "plots" / "overview.png").exists()
    assert len(list((out / "plots").glob("shift_*.png"))) == len(rep["shifts"])
    want = sim_report["shifts"]
    got = rep["shifts"]
    assert len(want) >= 2
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        assert (a["from"], a["to"]) == (b["from"], b["to"])
        assert abs(a["t_start"] - b["t_start"]) <= 0.020
        assert a["type"] == b["type"]
    assert len(rep["launches"]) == len(sim_report["launches"])
    for col in (
        "t_s",
        "vehicle_speed_kph",
        "vehicle_accel_mps2",
        "engine_speed_rpm",
        "shaft1_speed_rpm",
        "shaft2_speed_rpm",
        "engine_torque_nm",
        "cl1_roller_mm",
        "cl2_roller_mm",
        "odd_gear",
        "even_gear",
        "gear",
        "target_gear",
        "shift_from",
        "shift_to",
        "tcu_phase",
        "shift_type",
        "pedal_pct",
        "brake_pct",
        "cl1_torque_est_nm",
        "cl2_torque_est_nm",
    ):
        assert col in trace, col
    assert np.allclose(np.diff(trace["t_s"]), 0.01)


def test_analyze_samples_match_the_sim_trace(sim_log, analysis):
    _, sim, _ = sim_log
    _, _, trace = analysis
    n = min(len(sim["t_s"]), len(trace["t_s"]))
    assert n >= 1190
    assert np.allclose(trace["t_s"][:n], sim["t_s"][:n], atol=1e-6)
    for col in ("gear", "target_gear", "tcu_phase", "shift_type", "shift_from", "shift_to"):
        assert np.array_equal(trace[col][:n], sim[col][:n]), col
    # the speeds through the DBC's 0.25 rpm quantisation and the sensor model
    assert np.nanmax(np.abs(trace["engine_speed_rpm"][:n] - sim["engine_speed_rpm"][:n])) < 60


def test_analyze_estimator_matches_the_tcus_own_estimate(analysis):
    _, rep, _ = analysis
    for c in ("cl1", "cl2"):
        vs = rep["estimator"]["vs_tcu_estimate"][c]
        assert vs["samples"] > 50
        # the same estimator on the same inputs: only TCU_ESTIMATES' 0.25 Nm LSB apart
        # (measured 0.07 Nm); a larger gap means analyze no longer calls it as the TCU does
        assert vs["rms_diff_nm"] <= 1.0


def test_analyze_estimated_clutch_torque_vs_sim_truth(sim_log, analysis):
    _, sim, _ = sim_log
    _, _, trace = analysis
    n = min(len(sim["t_s"]), len(trace["t_s"]))
    err = estimator_error(
        {
            "t_s": sim["t_s"][:n],
            "cl1_torque_nm": sim["cl1_torque_nm"][:n],
            "cl2_torque_nm": sim["cl2_torque_nm"][:n],
            "cl1_torque_est_nm": trace["cl1_torque_est_nm"][:n],
            "cl2_torque_est_nm": trace["cl2_torque_est_nm"][:n],
        }
    )
    assert err["samples"] > 500
    # measured 4.3 to 5.5 Nm on this run with the estimator versions of 2026-12-13
    assert err["rms_error_nm"] <= 10.0, err


# Shift and launch ends from the bus alone. The sim's t_end is the plant's lock of the oncoming
# clutch with the off-going torque below 2 Nm; analyze sees the lock as the shaft running at
# engine speed (2 rpm noise on each speed, the damper's engine-vs-drum oscillation of up to
# ~15 rpm at lock-up) and the release as the modelled capacity at the measured roller. Both are
# on the 10 ms sample grid, and the true slip sits within a few rpm of zero for 10-20 ms before
# the plant locks, which no speed sensor resolves: 30 ms is three samples. Measured on demo and
# wot (seed 0): every shift and launch within 20 ms (30 ms over 27 runs of 9 scenarios, 3 seeds
# and mu_scale 0.75: 313 shifts and 52 launches, except two WLTC upshifts whose plant locks for
# one sample at 3 Nm of capacity and slips again).
T_END_TOLERANCE_S = 0.030


@pytest.fixture(scope="module", params=["demo", "wot"])
def full_run(request, tmp_path_factory):
    from plant_sim.lockstep_runner import LockstepRunner
    from plant_sim.scenario import load_scenario

    d = tmp_path_factory.mktemp(f"full-{request.param}")
    scenario = load_scenario(request.param)
    LockstepRunner(load_config(), scenario, bus_log=d / "bus.log", trace_csv=d / "trace.csv").run(
        scenario.duration_s
    )
    sim_report = compute_report(_read_trace(d / "trace.csv"))
    return d / "bus.log", sim_report, analyze_log(d / "bus.log", load_config()).report


def _t_leave(trace: dict, t_start: float) -> float:
    """The first sample after t_start whose TCU phase is not a shift phase."""
    t, phase = trace["t_s"], trace["tcu_phase"]
    after = np.flatnonzero((t > t_start + 1e-9) & ~np.isin(phase, (4, 5, 6, 7)))
    return float(t[after[0]]) if len(after) else float(t[-1])


def test_analyze_shift_and_launch_ends_match_the_sim(full_run):
    _, want, rep = full_run
    assert rep["metrics_report"]["sources"]["t_end"] == "clutch_lock"
    assert rep["metrics_report"]["sources"]["offgoing_torque"] == {
        "cl1": "cl1_capacity_est_nm",
        "cl2": "cl2_capacity_est_nm",
    }
    got = rep["shifts"]
    assert len(want["shifts"]) >= 5  # wot: 5 power-on upshifts (then it brakes to a stop)
    assert len(got) == len(want["shifts"])
    for a, b in zip(got, want["shifts"], strict=True):
        what = f"{b['from']}->{b['to']} at {b['t_start']:.2f} s"
        assert (a["from"], a["to"], a["type"]) == (b["from"], b["to"], b["type"]), what
        assert abs(a["t_start"] - b["t_start"]) <= 0.020, what
        assert abs(a["t_end"] - b["t_end"]) <= T_END_TOLERANCE_S + 1e-6, what
        assert abs(a["duration_s"] - b["duration_s"]) <= T_END_TOLERANCE_S + 0.020 + 1e-6, what
        assert a["completed"] and b["completed"], what
    assert len(rep["launches"]) == len(want["launches"]) >= 1
    for a, b in zip(rep["launches"], want["launches"], strict=True):
        assert abs(a["t_start"] - b["t_start"]) <= 0.020
        assert abs(a["t_end"] - b["t_end"]) <= T_END_TOLERANCE_S + 1e-6


def test_analyze_without_speed_or_roller_frames_falls_back(full_run, tmp_path):
    """No TRANS_SPEEDS: no lock can be seen, t_end is the TCU leaving its shift phases. No
    CLUTCH_GEAR_STATUS: locks from the speeds alone, the off-going clutch's torque unknown
    (counts as released)."""
    log, want, _ = full_run
    lines = log.read_text().splitlines()
    for drop, name in ((0x110, "TRANS_SPEEDS"), (0x130, "CLUTCH_GEAR_STATUS")):
        cut = tmp_path / f"no-{name}.log"
        cut.write_text("\n".join(ln for ln in lines if int(ln.split()[2][:3], 16) != drop) + "\n")
        res = analyze_log(cut, load_config())
        got, sources = res.report["shifts"], res.report["metrics_report"]["sources"]
        assert len(got) == len(want["shifts"]), name
        for a, b in zip(got, want["shifts"], strict=True):
            assert (a["from"], a["to"]) == (b["from"], b["to"]), name
            assert abs(a["t_start"] - b["t_start"]) <= 0.020, name
        if name == "TRANS_SPEEDS":
            assert sources["t_end"] == "tcu_phase"
            assert "cl1_locked" not in res.trace
            for a in got:
                assert a["t_end"] == pytest.approx(_t_leave(res.trace, a["t_start"]), abs=1e-6)
                assert a["completed"]
        else:
            assert sources["t_end"] == "clutch_lock"
            assert "cl1_capacity_est_nm" not in res.trace
            for a, b in zip(got, want["shifts"], strict=True):
                # without the capacity a shaft at engine speed is taken as locked even while
                # the clutch cannot hold it, and the off-going release is not seen: the lock
                # can only come earlier than with the roller positions
                assert a["t_start"] < a["t_end"] <= b["t_end"] + T_END_TOLERANCE_S + 1e-6, b


# --------------------------------------------------------------------------- messy logs


def _mangle(src: Path, dst: Path) -> dict:
    """Sim log with every kind of mess; returns what was put where (1-based line numbers)."""
    lines = src.read_text().splitlines()
    out: list[str] = ["# recorded on the proving ground", ""]
    info = {"corrupted": [], "crc_bad_line": None}
    plant_120 = 0
    for ln in lines:
        out.append(ln)
        no = len(out)
        if no == 40:
            out.append("(0.050000) vcan0 12#0011")  # 2-digit id
            info["corrupted"].append(len(out))
            out.append("garbage line here")
            info["corrupted"].append(len(out))
            out.append("(0.050000) vcan0 7FF#0011223344556677")  # unknown id
            out.append("(0.050000) vcan0 1234ABCD#00112233")  # extended id
            out.append("(0.050000) vcan0 100#R")  # remote
            out.append("(0.0500x0) vcan0 100#0011223344556677")  # bad timestamp
            info["corrupted"].append(len(out))
        if ln.split()[2].startswith("120#"):
            plant_120 += 1
            if plant_120 == 50:  # flip a bit of a WHEEL_SPEEDS payload: CRC error
                ts, ch, fr = out[-1].split()
                ident, data = fr.split("#")
                b = bytearray.fromhex(data)
                b[3] ^= 0x01
                out[-1] = f"{ts} {ch} {ident}#{b.hex().upper()}"
                info["crc_bad_line"] = len(out)
    text = "\n".join(out) + "\n" + "(12.5) vcan0 100#00112"  # cut short, no newline
    dst.write_text(text)
    return info


def test_messy_log_is_counted_and_corrupted_lines_reported(sim_log, tmp_path):
    log, _, sim_report = sim_log
    messy = tmp_path / "messy.log"
    info = _mangle(log, messy)

    rp = tmp_path / "rp"
    assert main(["replay", str(messy), "--out", str(rp), "--quiet"]) == 0
    rep = json.loads((rp / "report.json").read_text())
    sk = rep["input"]["skipped"]
    assert sk["comment"] == 1 and sk["blank"] == 1
    assert sk["unknown_id"] == 1 and sk["extended_id"] == 1 and sk["remote"] == 1
    assert sk["corrupted"] == 3 and sk["truncated_last_line"] == 1
    assert [n for n, _ in rep["input"]["corrupted_lines"]] == info["corrupted"]
    assert rep["plant_e2e"]["WHEEL_SPEEDS"].get("crc") == 1
    assert rep["tcu_frames"]["recorded"] > 1000

    an = tmp_path / "an"
    assert main(["analyze", str(messy), "--out", str(an), "--no-plots", "--quiet"]) == 0
    rep = json.loads((an / "report.json").read_text())
    assert [n for n, _ in rep["input"]["corrupted_lines"]] == info["corrupted"]
    assert rep["input"]["skipped"]["truncated_last_line"] == 1
    assert rep["e2e"]["WHEEL_SPEEDS"]["crc"] == 1
    assert sum(c["crc"] + c["dlc"] for c in rep["e2e"].values()) == 1
    assert len(rep["shifts"]) == len(sim_report["shifts"])
    assert info["crc_bad_line"] is not None


def test_messy_log_summary_names_the_corrupted_lines(sim_log, tmp_path, capsys):
    log, _, _ = sim_log
    messy = tmp_path / "messy.log"
    info = _mangle(log, messy)
    assert main(["replay", str(messy), "--out", str(tmp_path / "rp")]) == 0
    text = capsys.readouterr().out
    assert "3 corrupted" in text
    assert f"corrupted lines: {', '.join(str(n) for n in info['corrupted'])}" in text


# --------------------------------------------------------------------------- decoding


def test_vectorised_decode_and_crc_agree_with_the_codec():
    rng = random.Random(5)
    frames = []
    expect = []
    for i in range(400):
        m = rng.choice(list(CODEC.messages.values()))
        data = bytes(rng.randrange(256) for _ in range(m.dlc))
        if i % 3:
            data = bytearray(data)
            data[0] = m.crc_of(data)
            data = bytes(data)
        frames.append((i * 0.001, m.frame_id, data))
        expect.append((m, data))
    table = FrameTable.collect(frames)
    for fid, mf in table.messages.items():
        m = CODEC.by_id[fid]
        dec = decode_message(mf.words, m)
        ok, _ = e2e_ok(mf, m)
        rows = [d for mm, d in expect if mm.frame_id == fid]
        for k, data in enumerate(rows):
            ref = m.decode(data)
            for name, v in ref.items():
                assert dec[name][k] == v, (m.name, name)
            assert bool(ok[k]) == (data[0] == m.crc_of(data))


# --------------------------------------------------------------------------- play


def _short_log(src: Path, dst: Path, seconds: float) -> list:
    keep = [ln for ln in src.read_text().splitlines() if float(ln.split()[0][1:-1]) < seconds]
    dst.write_text("\n".join(keep) + "\n")
    return list(read_log(dst))


def _drain(bus, expect: int, timeout: float = 5.0) -> list[can.Message]:
    got = []
    end = time.monotonic() + timeout
    while len(got) < expect and time.monotonic() < end:
        m = bus.recv(0.1)
        if m is not None:
            got.append(m)
    return got


def test_play_onto_a_virtual_bus_with_timing_and_refreshed_crc(sim_log, tmp_path):
    log, _, _ = sim_log
    frames = _short_log(log, tmp_path / "short.log", 0.5)
    # shift the log's counters so that only a refresh makes them consecutive from 0
    channel = f"tcu-play-{uuid.uuid4().hex}"
    rx = can.Bus(interface="virtual", channel=channel)
    try:
        rc = main(
            [
                *("play", str(tmp_path / "short.log"), "-i", "virtual", "-c", channel),
                *("--refresh-e2e", "--exclude", "TCU_TIMING", "--quiet"),
            ]
        )
        assert rc == 0
        want = [f for f in frames if f.arbitration_id != CODEC["TCU_TIMING"].frame_id]
        got = _drain(rx, len(want))
    finally:
        rx.shutdown()
    assert len(got) == len(want)
    assert [m.arbitration_id for m in got] == [f.arbitration_id for f in want]
    # timing: receive times follow the log's timestamps (absolute deadlines, no drift)
    t_log = np.asarray([f.timestamp_s for f in want]) - want[0].timestamp_s
    t_rx = np.asarray([m.timestamp for m in got]) - got[0].timestamp
    dev = np.abs(t_rx - t_log)
    assert t_rx[-1] == pytest.approx(t_log[-1], abs=0.015)  # no drift over the log
    assert np.median(dev) < 0.002
    assert np.percentile(dev, 95) < 0.010
    assert dev.max() < 0.050  # a loaded CI machine may stall a thread now and then
    # E2E: every CRC right, counters consecutive per message starting at 0
    counters: dict[int, list[int]] = {}
    for m in got:
        mc = CODEC.by_id[m.arbitration_id]
        data = bytes(m.data)
        assert data[0] == mc.crc_of(data)
        counters.setdefault(m.arbitration_id, []).append(data[1] & 0xF)
    for seq in counters.values():
        assert seq == [k & 0xF for k in range(len(seq))]


def test_play_only_filter_loop_and_speed(sim_log, tmp_path):
    log, _, _ = sim_log
    frames = _short_log(log, tmp_path / "short.log", 0.2)
    channel = f"tcu-play-{uuid.uuid4().hex}"
    rx = can.Bus(interface="virtual", channel=channel)
    tx = can.Bus(interface="virtual", channel=channel)
    try:
        t0 = time.monotonic()
        stats = play_log(
            tmp_path / "short.log",
            tx,
            CODEC,
            only=["ENGINE_STATUS,TRANS_SPEEDS"],
            loop=True,
            max_passes=2,
            speed=2.0,
        )
        wall = time.monotonic() - t0
        n = sum(1 for f in frames if f.arbitration_id in (0x100, 0x110))
        got = _drain(rx, 2 * n)
    finally:
        tx.shutdown()
        rx.shutdown()
    assert stats.passes == 2 and stats.frames_sent == 2 * n == len(got)
    assert {m.arbitration_id for m in got} == {0x100, 0x110}
    assert stats.frames_filtered == 2 * (len(frames) - n)
    span = max(f.timestamp_s for f in frames) - frames[0].timestamp_s
    assert wall == pytest.approx((2 * span + 0.01) / 2.0, abs=0.05)
    s = stats.summary()
    assert s["lateness_max_s"] < 0.02


def test_play_unknown_message_name_is_a_one_line_error(sim_log, capsys):
    log, _, _ = sim_log
    rc = main(["play", str(log), "-i", "virtual", "-c", "x", "--only", "NOPE"])
    assert rc == 2
    assert "NOPE" in capsys.readouterr().err


def test_analyze_api_without_output_folder(sim_log):
    log, _, _ = sim_log
    res = analyze_log(log, load_config())
    assert len(res.trace["t_s"]) == res.report["samples"]
    assert res.report["input"]["frames_read"] > 9000


def test_bench_analyze_runs(tmp_path):
    proc = subprocess.run(
        [
            *(sys.executable, str(Path(__file__).resolve().parents[1] / "tools/bench_analyze.py")),
            *("--duration", "1", "--repeat", "1"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "ratio analyze / cantools" in proc.stdout
    assert "ratio tcu analyze / cantools" in proc.stdout


# ------------------------------------------------------------ time going back, cut frames


def _restamp(line: str, d: float) -> str:
    ts, rest = line[1:].split(")", 1)
    return f"({float(ts) + d:.6f}){rest}"


@pytest.mark.parametrize("kind", ["glitch", "step"])
def test_time_going_back_replays_identical_and_analyzes_the_same_shifts(sim_log, tmp_path, kind):
    """One frame stamped 5 s back (a glitch: held at the previous time) or the clock stepped
    5 s back for the rest of the log (shifted to continue): the replayed TCU sees the frames
    when they were sent, and analyze does not fold the overlap onto the earlier stretch."""
    log, _, sim_report = sim_log
    lines = log.read_text().splitlines(keepends=True)
    # the first frame of a TCU cycle in the 2-3 upshift's neighbourhood (an ENGINE_STATUS)
    i = next(k for k, ln in enumerate(lines) if ln.startswith("(6.500000)"))
    if kind == "glitch":
        lines[i] = _restamp(lines[i], -5.0)
    else:
        lines[i:] = [_restamp(ln, -5.0) for ln in lines[i:]]
    bad = tmp_path / f"{kind}.log"
    bad.write_text("".join(lines))

    res = replay_log(bad, load_config())
    assert res.report["result"] == "identical", res.report["first_divergence"]
    back = res.report["input"]["timestamps_back"]
    assert back == {
        "glitch": int(kind == "glitch"),
        "step": int(kind == "step"),
        "max_back_s": pytest.approx(5.0, abs=0.011),
    }
    assert res.report["input"]["backwards_jumps"][0][0] == i + 1

    rep = analyze_log(bad, load_config()).report
    got, want = rep["shifts"], sim_report["shifts"]
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        assert (a["from"], a["to"]) == (b["from"], b["to"])
        assert abs(a["t_start"] - b["t_start"]) <= 0.020
    assert rep["input"]["timestamps_back"][kind] == 1


def test_cut_last_frame_and_short_tcu_frame_are_not_divergences(sim_log, tmp_path):
    log, _, _ = sim_log
    lines = log.read_text().splitlines(keepends=True)
    j = max(k for k, ln in enumerate(lines[: len(lines) // 2]) if " 300#" in ln)
    # cut inside TCU_STATUS's data after an even number of hex digits, no newline
    cut = tmp_path / "cut.log"
    cut.write_text("".join(lines[:j]) + lines[j].rstrip("\n")[:-6])
    res = replay_log(cut, load_config())
    assert res.report["input"]["skipped"]["truncated_last_line"] == 1
    assert res.report["result"] == "identical", res.report["first_divergence"]
    tf = res.report["tcu_frames"]
    assert tf["extra_in_replay"] == 0 and tf["recorded_dlc_mismatch"] == 0

    # a short TCU_STATUS in the middle of the log: counted, not compared, not a divergence
    short = tmp_path / "short.log"
    mid = list(lines)
    mid[j] = mid[j].rstrip("\n")[:-12] + "\n"
    short.write_text("".join(mid))
    res = replay_log(short, load_config())
    tf = res.report["tcu_frames"]
    assert res.report["result"] == "identical", res.report["first_divergence"]
    assert tf["recorded_dlc_mismatch"] == 1 and tf["extra_in_replay"] == 0
    assert tf["missing_in_replay"] == 0
    assert res.report["messages"]["TCU_STATUS"]["recorded_dlc_mismatch_lines"] == [j + 1]
    rep = analyze_log(short, load_config()).report
    assert rep["e2e"]["TCU_STATUS"]["dlc"] == 1
