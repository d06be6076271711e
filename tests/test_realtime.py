"""Real time: the cyclic executive, the TCU and the plant as nodes on a real python-can bus.

Behaviour is asserted (launch, upshifts, safe state, recovery, clean stop); timing figures
are printed, and only bounded loosely — this machine is shared and noisy. The figures that
matter are measured on purpose by tools/bench_realtime.py.
"""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import cantools
import pytest
from vcan_support import PLANT, ROOT, TCU, read_candump, require_vcan, run_in_vcan

from plant_sim.run_cli import run_realtime_closed_loop
from tcu.config import load_config
from tcu.network.frame_codec import FrameCodec, default_dbc_path
from tcu.realtime.cyclic_executive import CyclicExecutive, percentile

_ids = itertools.count()

ACT = 0x200
STATUS = 0x300


def unique_channel(name: str) -> dict:
    return {"interface": "virtual", "channel": f"test-rt-{name}-{os.getpid()}-{next(_ids)}"}


# --------------------------------------------------------------------------- executive
def test_executive_keeps_absolute_deadlines_and_counts_skipped_cycles():
    """A fake clock: one slow cycle skips the deadlines it overran; no drift afterwards."""
    now = [100.0]
    times = []

    def cycle(t):
        times.append(t)
        if len(times) == 3:
            now[0] += 0.025  # the third cycle takes 25 ms: deadlines at 30 and 40 ms are gone
        else:
            now[0] += 0.001

    def sleep(s):
        now[0] += s + 0.0002  # every wake-up 0.2 ms late

    ex = CyclicExecutive(0.01, cycle, clock=lambda: now[0], sleep=sleep, manage_gc=False)
    st = ex.run(0.1)
    assert times[:4] == pytest.approx([0.0, 0.01, 0.02, 0.05])
    assert st.overruns == 2
    assert st.cycles == len(times) == 8  # 0,10,20,50,...,90 ms
    s = st.summary()
    assert s["lateness_max_ms"] == pytest.approx(0.2, abs=1e-6)
    assert s["compute_max_ms"] == pytest.approx(25.0, abs=1e-6)
    assert s["clock_reads_per_cycle"] == pytest.approx(2.0, abs=0.01)
    assert percentile([1.0, 2.0, 3.0, 4.0], 50) == 2.0


def test_start_up_cycle_is_reported_on_its_own_not_as_an_overrun():
    now = [100.0]
    times = []

    def cycle(t):
        times.append(t)
        now[0] += 0.023 if len(times) == 1 else 0.001  # a cold first cycle: 23 ms

    def sleep(s):
        now[0] += s

    st = CyclicExecutive(0.01, cycle, clock=lambda: now[0], sleep=sleep, manage_gc=False).run(0.1)
    assert times[:2] == pytest.approx([0.0, 0.03])  # the deadlines at 10 and 20 ms skipped
    s = st.summary()
    assert (s["overruns"], s["startup_skipped"]) == (0, 2)
    assert s["first_cycle_ms"] == pytest.approx(23.0)
    assert s["compute_max_ms"] == pytest.approx(1.0)  # the steady state only
    assert s["cycles"] == len(times) == 8


def test_late_cycles_are_recorded_and_matched_against_an_idle_loop():
    """Late wake-ups and overruns are kept with their deadlines on the monotonic clock, so the
    benchmark can tell a stall that an idle loop beside the node shared (the machine's) from
    one of the node's own."""
    now = [100.0]
    n = [0]

    def cycle(t):
        n[0] += 1
        now[0] += 0.025 if n[0] == 3 else 0.001  # the third cycle overruns by itself

    def sleep(s):
        now[0] += s + (0.007 if n[0] == 5 else 0.0)  # wake-up for 70 ms: 7 ms late

    ex = CyclicExecutive(0.01, cycle, clock=lambda: now[0], sleep=sleep, manage_gc=False)
    events = ex.run(0.1).summary()["late_events"]
    assert [(round(d - 100.0, 3), k) for d, _lat, _c, k in events] == [(0.02, 2), (0.07, 0)]
    assert events[1][1] == pytest.approx(0.007)

    bench = _load_tool("bench_realtime")
    node = {"late_events": [[10.0, 0.030, 0.001, 3], [20.0, 0.001, 0.025, 2]]}
    idle = {"late_events": [[10.005, 0.028, 0.0, 2]]}  # the first stall, seen by both
    assert bench.shared_stalls(node, idle) == (2, 1)
    assert bench.shared_stalls(node, None) == (2, 0)


def _load_tool(name: str):
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "tools" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_executive_real_clock_stop_and_ring():
    ex = CyclicExecutive(0.005, lambda t: None, stats_capacity=16)
    calls = []
    ex.cycle = lambda t: (calls.append(t), len(calls) >= 40 and ex.stop())
    st = ex.run(5.0)
    assert 40 <= st.cycles <= 41
    assert st.summary()["samples"] == 16  # the ring keeps the last 16
    sig = st.timing_signals()
    assert set(sig) == {"overruns", "lateness_p99_ms", "compute_p99_ms"}


# --------------------------------------------------------------------------- closed loop
def test_closed_loop_in_threads_on_virtual_bus_launches_and_upshifts(tmp_path):
    cfg = load_config()
    res = run_realtime_closed_loop(
        cfg, "demo", 11.0, bus_options=unique_channel("loop"), log_path=tmp_path / "bus.log"
    )
    tcu, plant = res["tcu"], res["plant"]
    print("\nnative, in-process virtual bus:")
    print(res["tcu_node"].stats.format("tcu  "))
    print(res["plant_node"].stats.format("plant"))
    gears = [g for _, g in res["gear_changes"]]
    assert gears[:3] == [1, 2, 3], res["gear_changes"]
    assert res["max_gear"] >= 3
    # Timing, loosely: a noisy shared machine, not a benchmark.
    assert tcu["overruns"] <= 0.05 * tcu["cycles"]
    assert plant["overruns"] <= 0.05 * plant["cycles"]
    assert tcu["frames_rx"] > 0.8 * 4.5 * tcu["cycles"]  # ~4.5 plant frames per 10 ms
    assert tcu["compute_p50_ms"] < 5.0
    # No frame lost or rejected by the E2E checks on either side.
    assert all(not c for c in res["tcu_node"].inputs.e2e_counts().values())
    assert res["plant_node"].node.rejected == 0
    # Every frame decodes with cantools; the TCU_TIMING frame carries the executive's figures.
    db = cantools.database.load_file(str(default_dbc_path()))
    frames = read_candump(tmp_path / "bus.log")
    timing = [db.decode_message(0x320, d) for _, i, d in frames if i == 0x320]
    assert len(timing) >= 100
    assert timing[-1]["LatenessP99"] > 0.0
    for _, ident, data in frames[:: max(1, len(frames) // 500)]:
        db.decode_message(ident, data)


def test_plant_missing_clutches_open_then_recovery(tmp_path):
    cfg = load_config()
    reports: list[str] = []
    delay = 1.5
    res = run_realtime_closed_loop(
        cfg,
        "demo",
        6.0,
        bus_options=unique_channel("missing"),
        log_path=tmp_path / "bus.log",
        plant_delay_s=delay,
        report=reports.append,
    )
    codec = FrameCodec()
    act, status = codec["TCU_ACTUATOR_CMD"], codec["TCU_STATUS"]
    frames = read_candump(tmp_path / "bus.log")
    t0 = frames[0][0]
    plant_ids = {m.frame_id for m in codec.sent_by("PLANT")}
    first_plant = min(t for t, i, _ in frames if i in plant_ids) - t0
    assert first_plant >= delay - 0.3
    before = [act.decode(d) for t, i, d in frames if i == ACT and t - t0 < first_plant]
    assert len(before) >= 100  # the TCU runs without the plant ...
    for v in before:  # ... with the clutches commanded open
        assert v["ClutchesOpenRequest"] == 1
        assert v["Cl1RollerCmd"] == 0 and v["Cl2RollerCmd"] == 0
    assert any("missing plant frames" in r and "ENGINE_STATUS" in r for r in reports), reports
    assert any("present again" in r for r in reports), reports
    # Recovery: inputs valid, out of the safe state, the clutch closes for creep/launch.
    after = [(t - t0, i, d) for t, i, d in frames if t - t0 > first_plant]
    st = [status.decode(d) for _, i, d in after if i == STATUS]
    assert any(v["InputsValid"] == 1 and v["ShiftPhase"] != 9 for v in st)
    cmds = [act.decode(d) for _, i, d in after if i == ACT]
    assert any(v["ClutchesOpenRequest"] == 0 and v["Cl1RollerCmd"] > 1.0 for v in cmds)
    assert res["max_gear"] >= 1


def test_stop_while_driving_sends_clutches_open_last(tmp_path):
    """Stopping the node mid-launch: the last actuator frame commands the clutches open."""
    cfg = load_config()
    res = run_realtime_closed_loop(
        cfg,
        "demo",
        4.0,
        bus_options=unique_channel("stop"),
        log_path=tmp_path / "bus.log",
        trace_path=tmp_path / "plant.csv",
    )
    rows = (tmp_path / "plant.csv").read_text().splitlines()
    assert rows[0].startswith("t_s,vehicle_speed_kph,")
    assert 300 <= len(rows) - 1 <= 401  # one row per 10 ms plant cycle
    act = FrameCodec()["TCU_ACTUATOR_CMD"]
    cmds = [act.decode(d) for _, i, d in read_candump(tmp_path / "bus.log") if i == ACT]
    assert any(v["Cl1RollerCmd"] > 1.0 for v in cmds)  # it was driving
    last = cmds[-1]
    assert last["ClutchesOpenRequest"] == 1
    assert last["Cl1RollerCmd"] == 0 and last["Cl2RollerCmd"] == 0
    assert res["tcu_node"].out.clutches_open_request


def test_tcu_run_sigterm_exits_cleanly_with_clutches_open(tmp_path):
    log = tmp_path / "tcu.log"
    stats = tmp_path / "stats.json"
    env = dict(os.environ)
    # No -i/-c: the bus comes from CAN_INTERFACE / CAN_CHANNEL, as with python-can's CLIs.
    env.update(CAN_INTERFACE="virtual", CAN_CHANNEL=f"test-rt-sigterm-{os.getpid()}")
    code = TCU
    proc = subprocess.Popen(
        [sys.executable, "-c", code, "run", "--log", str(log), "--stats-json", str(stats)],
        stderr=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=env,
        cwd=ROOT,
    )
    try:
        line = proc.stderr.readline()
        assert "tcu run: on" in line, line
        time.sleep(1.3)  # past the first missing-frames report
        t_kill = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(5.0)
        elapsed = time.monotonic() - t_kill
    finally:
        if proc.poll() is None:
            proc.kill()
    err = line + proc.stderr.read()
    assert rc == 0, err
    assert elapsed < 1.0, elapsed
    assert "missing plant frames" in err
    assert "overruns" in err  # the statistics line on exit
    assert stats.exists()
    act = FrameCodec()["TCU_ACTUATOR_CMD"]
    cmds = [act.decode(d) for _, i, d in read_candump(log) if i == ACT]
    assert len(cmds) > 50
    assert cmds[-1]["ClutchesOpenRequest"] == 1
    assert cmds[-1]["Cl1RollerCmd"] == 0 and cmds[-1]["Cl2RollerCmd"] == 0


def test_plant_sim_run_alone_keeps_clutches_open_and_writes_trace(tmp_path):
    """The plant as a HIL simulator with no TCU on the bus: runs, traces, clutches open."""
    code = PLANT
    trace, stats, log = tmp_path / "trace.csv", tmp_path / "plant.json", tmp_path / "plant.log"
    res = subprocess.run(
        [sys.executable, "-c", code, "run", "-i", "virtual", "-c", f"test-rt-plant-{os.getpid()}",
         "--duration", "1.0", "--trace", str(trace), "--stats-json", str(stats),
         "--log", str(log)],
        capture_output=True, text=True, timeout=60, cwd=ROOT,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "cycles of 10 ms" in res.stderr  # the statistics line
    import csv

    rows = list(csv.DictReader(trace.open()))
    assert 90 <= len(rows) <= 100  # one per cycle (skipped cycles, if any, have none)
    assert all(float(r["cl1_roller_mm"]) == 0.0 and float(r["cl2_roller_mm"]) == 0.0 for r in rows)
    ids = {i for _, i, _ in read_candump(log)}
    assert {0x100, 0x110, 0x120, 0x130, 0x140} <= ids


# --------------------------------------------------------------------------- vcan0 in UML
@pytest.mark.vcan
def test_plant_and_tcu_as_processes_on_vcan0(tmp_path):
    require_vcan()
    py = sys.executable
    dump, tlog = tmp_path / "candump.log", tmp_path / "tcu.log"
    tstats, pstats = tmp_path / "tcu.json", tmp_path / "plant.json"
    tcu, plant = TCU, PLANT
    # The TCU ends by SIGTERM while driving (timeout --preserve-status keeps its exit code);
    # the plant holds its scenario until the first TCU frame, then drives the demo.
    script = textwrap.dedent(
        f"""
        cd {ROOT}
        candump -L vcan0 > {dump} & C=$!
        {py} -c '{plant}' run -i socketcan -c vcan0 --wait-tcu 30 --duration 30 \\
            --stats-json {pstats} --quiet & P=$!
        timeout --preserve-status -s TERM 17 {py} -c '{tcu}' run -i socketcan -c vcan0 \\
            --log {tlog} --stats-json {tstats}
        R=$?
        kill -TERM $P; wait $P; PR=$?
        sleep 0.2; kill $C
        echo "tcu=$R plant=$PR"
        test $R -eq 0 -a $PR -eq 0
        """
    )
    run_in_vcan(script, "demo over vcan0", guest_timeout_s=90)
    db = cantools.database.load_file(str(default_dbc_path()))
    frames = read_candump(dump)
    assert len(frames) > 5000
    gears, acts = [], []
    for _, ident, data in frames:
        v = db.decode_message(ident, data)  # every frame on the wire decodes
        if ident == STATUS:
            gears.append(v["CurrentGear"])
        elif ident == ACT:
            acts.append(v)
    assert max(gears) >= 3
    assert any(a["Cl1RollerCmd"] > 1.0 for a in acts)
    assert acts[-1]["ClutchesOpenRequest"] == 1  # the TCU's last word: clutches open
    import json

    t = json.loads(tstats.read_text())
    assert t["max_gear"] >= 3
    assert t["frames_rx"] > 1000
    for name, counts in t["e2e"].items():  # kernel sockets: no corrupt frames, no loss
        assert not counts, (name, counts)


def test_rt_priority_refused_falls_back_with_a_warning(monkeypatch):
    import tcu.realtime.cyclic_executive as ce

    def refuse(*_args):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(ce.os, "sched_setscheduler", refuse)
    warnings: list[str] = []
    ex = CyclicExecutive(0.002, lambda t: None, rt_priority=50, warn=warnings.append)
    st = ex.run(0.01)
    assert st.rt_policy == "SCHED_OTHER"
    assert 1 <= st.cycles + st.overruns <= 6  # a loaded machine may skip a 2 ms cycle
    assert warnings and "SCHED_FIFO" in warnings[0]
