"""`canplayer` puts a recorded plant back on kernel vcan0; a live `tcu run` reacts as it did live.

Shown by (real-time issue): a live closed-loop run (`plant-sim run --scenario wot` and
`tcu run`, two processes on vcan0, `candump -L` recording) is recorded; its plant frames
(the PLANT messages of dbc/dct.dbc) are kept; in a second, independent vcan0 (each
`tools/vcan-run` call boots its own guest) a fresh `tcu run` listens while `canplayer`
replays them with the recorded timing. The replayed TCU is open loop (its commands move
nothing), so it can only do what it did live if its reaction depends on the frames alone
and if it reads every frame in the same cycle, relative to the first one, as live. The
second needs the plant's frames to fall well inside the TCU's cycle, not at its read, in
both runs: live, the plant is started at a chosen phase of the TCU's cycle
(`plant-sim run --phase-ms`), and canplayer is too (see step 3). Without this, 1 replay in 3
diverged in the 2-3 upshift's inertia phase and went to LIMP_EVEN on P1710; and once in CI a
live plant whose frames came 9.4 ms after the TCU's send (0.6 ms before its read) had
inputs read one cycle late that the replay did not have, and the replay left gear 1 early.

Compared, after aligning both TCU logs on their first plant frame:

- the gear sequence (0, 1, 2, 3: launch and two upshifts) and the sequence of shift phases;
- the times of the launch, of every shift start (SHIFT_PREP) and of every gear change, within
  SHIFT_TOL_S = 20 ms (two cycles). Both first plant frames are read in the cycle after
  they arrive, so the alignment is exact to the cycle; what remains is a frame that jitter
  (TCU wake-up lateness, canplayer's lateness: a few ms at p99 in UML, README-vcan.md)
  moves into the neighbouring cycle, acted on one cycle (10 ms) early or late. Measured
  with both phases set: 0 or -10 ms for every event in 4 of 4 runs (one needed a second
  replay); 10-20 ms before the phase lock. A real divergence is far larger (a shift phase
  lasts 50-400 ms);
- the roller position commands of TCU_ACTUATOR_CMD, the replay interpolated on the live
  time base: correlation > 0.99 at zero lag, and at the best whole-cycle lag (|lag| <= 2
  cycles) an RMS difference < ROLLER_RMS_MM = 0.3 mm (the rollers travel tens of mm;
  measured 0.000-0.026 mm: the same commands in the same cycles; the diverged run was
  10-18 mm off for 0.35 s).

Both TCU logs stamp a frame with the time of the cycle that read or sent it, so every time
here is a multiple of the cycle apart; canplayer's own timing is checked against the
recording from the replay's candump (kernel time stamps).
"""

from __future__ import annotations

import json
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from vcan_support import PLANT, ROOT, TCU, read_candump, require_vcan, run_in_vcan

from tcu.network.frame_codec import FrameCodec

SHIFT_TOL_S = 0.020
AIM_MS = 1.0  # canplayer's start, ms after a TCU_ACTUATOR_CMD frame
PLANT_PHASE_MS = 2.0  # the live plant's cycle start, ms after the TCU's first frame
CYCLE_S = 0.010  # tcu.cycle_ms
ROLLER_RMS_MM = 0.3
RUN_ATTEMPTS = 6

# ShiftPhase values (dbc/dct.dbc comment on TCU_STATUS.ShiftPhase)
LAUNCH, SHIFT_PREP = 2, 4


# Feeds canplayer's stdin at a chosen phase of the TCU's cycle. canplayer starts its clock
# when it reads the first line, so holding the file back until then sets the phase of all
# replayed frames. Raw AF_CAN socket (no python-can: faster start in UML).
FEEDER = """
import socket, struct, sys, time
path, phase_s = sys.argv[1], float(sys.argv[2])
data = open(path, "rb").read()
s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
s.setsockopt(socket.SOL_CAN_RAW, socket.CAN_RAW_FILTER, struct.pack("=II", 0x200, 0x7FF))
s.bind(("vcan0",))
s.settimeout(30.0)
for _ in range(3):  # a few TCU_ACTUATOR_CMD frames: the TCU is up and cycling
    s.recv(16)
time.sleep(phase_s)
sys.stdout.buffer.write(data)
"""


def plant_phase_ms(frames: list[tuple[float, int, bytes]], plant_ids: set[int]) -> np.ndarray:
    """For every plant frame: ms since the TCU's latest TCU_ACTUATOR_CMD (its cycle's send)."""
    last, out = None, []
    for t, ident, _ in frames:
        if ident == 0x200:
            last = t
        elif ident in plant_ids and last is not None:
            out.append((t - last) * 1e3)
    return np.array(out)


def _pcts(phase_ms: np.ndarray) -> list[float]:
    return np.percentile(phase_ms, [1, 50, 99, 100]).round(2).tolist()


def _between_reads(phase_ms: np.ndarray) -> bool:
    """The plant's frames came well after one TCU cycle's send and well before the next
    cycle's read (the TCU reads, computes ~0.4-1 ms, sends), so each is read in one cycle."""
    lo, hi = np.percentile(phase_ms, [1, 99])
    return bool(0.3 < lo and hi < 9.3)


def tcu_reaction(log: Path, codec: FrameCodec) -> dict:
    """TCU_STATUS changes and roller commands, timed from the first plant frame in the log."""
    plant_ids = {m.frame_id for m in codec.sent_by("PLANT")}
    status, act = codec["TCU_STATUS"], codec["TCU_ACTUATOR_CMD"]
    frames = read_candump(log)
    t0 = next(t for t, ident, _ in frames if ident in plant_ids)
    changes, rollers, last = [], [], None
    for t, ident, data in frames:
        if ident == status.frame_id:
            v = status.decode(data)
            state = (int(v["CurrentGear"]), int(v["ShiftPhase"]))
            if state != last:
                changes.append((t - t0, *state))
                last = state
        elif ident == act.frame_id:
            v = act.decode(data)
            rollers.append((t - t0, v["Cl1RollerCmd"], v["Cl2RollerCmd"]))
    gears = [g for _, g, _ in changes]
    return {
        "changes": changes,
        "gears": [g for i, g in enumerate(gears) if i == 0 or g != gears[i - 1]],
        "phases": [p for _, _, p in changes],
        "launch": [t for t, _, p in changes if p == LAUNCH],
        "shift_starts": [t for t, _, p in changes if p == SHIFT_PREP],
        "gear_changes": [t for i, (t, g, _) in enumerate(changes) if i and g != changes[i - 1][1]],
        "rollers": np.array(rollers),
    }


@pytest.mark.vcan
def test_canplayer_replay_of_a_live_plant_drives_tcu_as_live(tmp_path):
    require_vcan()
    py = sys.executable
    codec = FrameCodec()
    dump, live = tmp_path / "live_candump.log", tmp_path / "live.log"
    plant_only, replayed = tmp_path / "plant_only.log", tmp_path / "replayed.log"
    replay_dump, stats = tmp_path / "replay_candump.log", tmp_path / "replayed.json"
    live_stats = tmp_path / "live.json"

    # 1) live: plant and TCU as two processes on this guest's vcan0, candump recording.
    #    The plant holds its scenario (sending nothing) until the TCU's first frame, and
    #    starts its cycle PLANT_PHASE_MS after it: its frames, sent after its 10 steps
    #    (1-2 ms in UML), reach the TCU mid-cycle, and the TCU's reach it mid-cycle too.
    plant_ids = {m.frame_id for m in codec.sent_by("PLANT")}
    for attempt in range(1, RUN_ATTEMPTS + 1):
        run_in_vcan(
            textwrap.dedent(
                f"""
                cd {ROOT}
                candump -L vcan0 > {dump} & C=$!
                {py} -c '{PLANT}' run -i socketcan -c vcan0 --scenario wot --duration 12 \\
                    --wait-tcu 5 --phase-ms {PLANT_PHASE_MS} --quiet & P=$!
                {py} -c '{TCU}' run -i socketcan -c vcan0 --duration 14 --log {live} \\
                    --stats-json {live_stats}
                R=$?
                wait $P; PR=$?
                sleep 0.2; kill $C
                echo "tcu=$R plant=$PR"
                test $R -eq 0 -a $PR -eq 0
                """
            ),
            f"live run, attempt {attempt}",
        )

        # 2) the plant's frames only, as candump lines canplayer reads (interface vcan0 kept)
        lines = [
            line
            for line in dump.read_text().splitlines(keepends=True)
            if line.strip() and int(line.split()[2].split("#")[0], 16) in plant_ids
        ]
        plant_only.write_text("".join(lines))
        assert len(lines) > 4000, len(lines)  # 4 messages at 10 ms and one at 20 ms for 12 s

        # The precondition of the comparison, checked on the live run like on the replay's
        # below. Its phase is set, but a busy host can still delay the plant by a cycle.
        # A cycle the live TCU skipped (an overrun: the whole guest stalls now and then on a
        # busy host) changes its commands from there on; the replay could not match it.
        live_phase = plant_phase_ms(read_candump(dump), plant_ids)
        live_overruns = json.loads(live_stats.read_text())["overruns"]
        print(
            f"live plant frames after the TCU's send, p1/p50/p99/max ms: {_pcts(live_phase)}; "
            f"TCU overruns {live_overruns}"
        )
        if _between_reads(live_phase) and live_overruns == 0:
            break
    else:
        pytest.fail(
            f"in {RUN_ATTEMPTS} live runs the plant's frames straddled the TCU's read or the "
            "TCU overran"
        )

    # 3) replay on a fresh vcan0. Where in the TCU's 10 ms cycle the plant frames fall decides
    #    in which cycle the TCU reads them. Left to chance (canplayer started whenever), they
    #    may fall just at a cycle's read, and jitter then moves some into the next cycle: the
    #    inertia phase's slip control, open loop here (the replayed rollers do not answer
    #    this TCU), then drifts until the actuator monitor flags P1710 (seen in 1 run of 3).
    #    So canplayer is started AIM_MS after a TCU send. How late its frames then come is
    #    canplayer's own affair (it polls every 1 ms and oversleeps, and starts its clock when
    #    its read of stdin returns): 0.6-4 ms on an idle machine, up to 8 ms when the host is
    #    busy, different from run to run (measured). A replay whose frames straddled the TCU's
    #    read cannot be compared with the live run (its inputs differ by a cycle), so it is
    #    repeated, at most RUN_ATTEMPTS times (like the live run), each aimed so that the
    #    last one's median would have fallen mid-cycle; every attempt's phases are printed.
    rec = read_candump(plant_only)
    aim_ms = AIM_MS
    feeder = tmp_path / "feed_canplayer.py"
    feeder.write_text(FEEDER)
    for attempt in range(1, RUN_ATTEMPTS + 1):
        run_in_vcan(
            textwrap.dedent(
                f"""
                cd {ROOT}
                candump -L vcan0 > {replay_dump} & C=$!
                {py} -c '{TCU}' run -i socketcan -c vcan0 --duration 14 --log {replayed} \\
                    --stats-json {stats} & T=$!
                {py} {feeder} {plant_only} {aim_ms / 1e3:.4f} | canplayer vcan0=vcan0
                CP=$?
                wait $T; R=$?
                sleep 0.2; kill $C
                echo "tcu=$R canplayer=$CP"
                test $R -eq 0 -a $CP -eq 0
                """
            ),
            f"replay, attempt {attempt}",
        )

        # canplayer put every plant frame back, with the recorded timing
        rep = [(t, i, d) for t, i, d in read_candump(replay_dump) if i in plant_ids]
        assert [(i, d) for _, i, d in rep] == [(i, d) for _, i, d in rec]
        rec_t, rep_t = np.array([f[0] for f in rec]), np.array([f[0] for f in rep])
        skew = (rep_t - rep_t[0]) - (rec_t - rec_t[0])
        max_skew = np.abs(skew).max()
        rep_overruns = json.loads(stats.read_text())["overruns"]
        print(
            f"canplayer timing vs recorded: max |skew| {max_skew * 1e3:.2f} ms; "
            f"TCU overruns {rep_overruns}"
        )

        rep_phase = plant_phase_ms(read_candump(replay_dump), plant_ids)
        print(
            f"replayed plant frames after the TCU's send, p1/p50/p99/max ms: "
            f"{_pcts(rep_phase)} (canplayer started {aim_ms:.2f} ms after a send)"
        )
        # canplayer more than 50 ms off the recording (it oversleeps on a busy host), or a
        # skipped TCU cycle: this replay's inputs are not the live run's; repeat it.
        if _between_reads(rep_phase) and max_skew < 0.050 and rep_overruns == 0:
            break
        # canplayer's own lateness this time: aim the next replay so its median lands mid-cycle
        aim_ms = float(np.clip((aim_ms + 5.0 - np.median(rep_phase)) % 10.0, 0.5, 9.0))
    else:
        pytest.fail(
            f"in {RUN_ATTEMPTS} replays canplayer's frames straddled the TCU's read, were "
            "more than 50 ms off their recorded timing, or the TCU overran"
        )

    st = json.loads(stats.read_text())
    assert st["frames_rx"] == len(rec)  # nothing lost, and no other frame was admitted
    for name, counts in st["e2e"].items():  # the recorded counters and CRCs are accepted
        assert not counts, (name, counts)

    a, b = tcu_reaction(live, codec), tcu_reaction(replayed, codec)
    print("live    :", [(round(t, 3), g, p) for t, g, p in a["changes"]])
    print("replayed:", [(round(t, 3), g, p) for t, g, p in b["changes"]])
    assert a["gears"][:4] == [0, 1, 2, 3], a["gears"]  # the live run launched and upshifted
    assert b["gears"] == a["gears"]
    assert b["phases"] == a["phases"]
    for key in ("launch", "shift_starts", "gear_changes"):
        assert len(a[key]) == len(b[key]) and a[key], (key, a[key], b[key])
        diff = np.array(b[key]) - np.array(a[key])
        print(f"{key}: replayed - live = {np.round(diff * 1e3).astype(int).tolist()} ms")
        assert np.abs(diff).max() <= SHIFT_TOL_S, (key, diff)

    # Roller commands while the plant was on the bus. Both logs are stamped with their
    # cycle's time, so the replay is compared on the live time base at whole-cycle lags.
    ra, rb = a["rollers"], b["rollers"]
    end = min(ra[-1, 0], rb[-1, 0], rec[-1][0] - rec[0][0])
    ra = ra[(ra[:, 0] >= 0) & (ra[:, 0] <= end)]
    for col, name in ((1, "Cl1RollerCmd"), (2, "Cl2RollerCmd")):
        live_cmd = ra[:, col]
        assert np.ptp(live_cmd) > 5.0, name  # the roller really moved

        def rms(lag: float, col=col, live_cmd=live_cmd) -> float:
            rep_cmd = np.interp(ra[:, 0] + lag, rb[:, 0], rb[:, col])
            return float(np.sqrt(np.mean((live_cmd - rep_cmd) ** 2)))

        corr = np.corrcoef(live_cmd, np.interp(ra[:, 0], rb[:, 0], rb[:, col]))[0, 1]
        by_lag = {k: rms(k * CYCLE_S) for k in range(-3, 4)}
        best = min(by_lag, key=by_lag.get)
        print(
            f"{name}: correlation {corr:.5f}, RMS difference {by_lag[0]:.3f} mm at lag 0, "
            f"{by_lag[best]:.3f} mm at lag {best * 10:+d} ms"
        )
        assert corr > 0.99, (name, corr)
        assert abs(best) <= 2 and by_lag[best] < ROLLER_RMS_MM, (name, by_lag)
