"""``plant-sim run``: the simulated powertrain alone on a CAN bus, in real time.

It serves as a hardware-in-the-loop simulator for any TCU that speaks dbc/dct.dbc (this
project's ``tcu run``, or somebody else's on ``can0``). Every cycle (10 ms by default) it
takes the TCU's frames that arrived (E2E-checked by ``PlantCanNode``; with the actuator
command missing the clutches stay open), steps the powertrain at ``plant.step_ms`` (0.5 ms:
twenty steps a cycle), lets the scenario's driver act, and sends its sensor frames at their
DBC periods.

``run_realtime_closed_loop()`` runs this plant and ``tcu.realtime.TcuNode`` in two threads,
each with its own bus on one channel (python-can ``virtual`` by default; ``socketcan`` on
vcan0 works the same), so ``tcu sim --realtime`` can be wired to it.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import signal
import sys
import threading
import time
from pathlib import Path

import can

from plant_sim.can_node import PlantCanNode
from plant_sim.driveline import S1, S2, D, E
from plant_sim.powertrain import RPM
from plant_sim.scenario import Scenario, load_scenario
from plant_sim.vehicle_setup import vehicle_for
from tcu.cli.common import add_bus_options, add_config_options, bus_kwargs
from tcu.config import load_config
from tcu.network.candump_log import CandumpWriter
from tcu.network.frame_codec import FrameCodec
from tcu.network.periodic_sender import PeriodicSender
from tcu.realtime.cyclic_executive import CyclicExecutive
from tcu.realtime.frame_io import FrameIO
from tcu.realtime.tcu_node import TcuNode, filters_for, log_channel_name, open_bus

PLANT_TRACE_COLUMNS = (
    "t_s",
    "vehicle_speed_kph",
    "vehicle_accel_mps2",
    "engine_speed_rpm",
    "drum_speed_rpm",
    "shaft1_speed_rpm",
    "shaft2_speed_rpm",
    "engine_torque_nm",
    "cl1_torque_nm",
    "cl2_torque_nm",
    "cl1_roller_cmd_mm",
    "cl2_roller_cmd_mm",
    "cl1_roller_mm",
    "cl2_roller_mm",
    "odd_gear",
    "even_gear",
    "pedal_pct",
    "brake_pct",
    "cl1_temp_c",
    "cl2_temp_c",
    "torque_req_mode",
    "torque_req_nm",
    "stalled",
)

_channel_ids = itertools.count()


class PlantRealtimeNode:
    """The powertrain, its sensors and the scenario's driver on one bus, in real time."""

    def __init__(
        self,
        cfg: dict,
        scenario: Scenario,
        bus: can.BusABC,
        *,
        seed: int = 0,
        cycle_ms: float = 10.0,
        codec: FrameCodec | None = None,
        log: CandumpWriter | None = None,
        trace_path: str | Path | None = None,
        rt_priority: int | None = None,
        channel_name: str | None = None,
    ):
        self.cfg = cfg
        self.codec = codec or FrameCodec()
        self.plant, self.sensors, self.driver = vehicle_for(cfg, scenario, seed)
        self.node = PlantCanNode(self.codec)
        self.sender = PeriodicSender(self.codec, "PLANT", channel_name)
        self.bus = bus
        self.dt = cfg["plant"]["step_ms"] / 1000.0
        self.cycle_s = cycle_ms / 1000.0
        self.substeps = max(1, round(self.cycle_s / self.dt))
        self.executive = CyclicExecutive(self.cycle_s, self._cycle, rt_priority=rt_priority)
        self.stats = self.executive.stats
        self.io = FrameIO(bus, self.stats)
        self.log = log
        self.trace_path = Path(trace_path) if trace_path else None
        self._trace_fh = None
        self._trace = None
        self.drv_in = self.driver.step(0.0, 0.0, 0.0, self.cycle_s)
        self._wall_offset = 0.0

    def stop(self) -> None:
        self.executive.stop()

    def run(self, duration_s: float | None = None, start_at: float | None = None) -> dict:
        """Run in real time; ``start_at`` (``time.monotonic``) is cycle 0's deadline."""
        self._wall_offset = time.time() - time.monotonic()
        if self.trace_path:
            self._trace_fh = open(self.trace_path, "w", newline="", buffering=1 << 16)  # noqa: SIM115
            self._trace = csv.writer(self._trace_fh)
            self._trace.writerow(PLANT_TRACE_COLUMNS)
        try:
            self.executive.run(duration_s, start_at)
        finally:
            if self._trace_fh:
                self._trace_fh.close()
        return self.stats.summary()

    def _cycle(self, t: float) -> None:
        pt, node, log = self.plant, self.node, self.log
        stamp = self._wall_offset + self.executive.t0 + t
        for fid, data in self.io.drain():
            node.feed(fid, data, t)
            if log is not None:
                log.write(stamp, fid, data)
        cmd = node.commands(t)
        drv = self.drv_in
        dt = self.dt
        pt.run(cmd, drv, dt, self.substeps)
        t_end = t + self.substeps * dt
        drv = self.drv_in = self.driver.step(
            t_end, pt.vehicle_speed_mps * 3.6, pt.accel_mps2, self.cycle_s
        )
        signals = self.sensors.frames(pt, drv)
        for msg in self.sender.due(t, signals):
            self.io.send(msg)
            if log is not None:
                log.write(stamp, msg.arbitration_id, msg.data)
        if self._trace is not None:
            self._trace.writerow([f"{v:.6g}" for v in self._row(t_end, cmd, drv)])

    def _row(self, t, cmd, drv) -> tuple:
        pt = self.plant
        dl = pt.driveline
        w = dl.omega
        return (
            t,
            pt.vehicle_speed_mps * 3.6,
            pt.accel_mps2,
            w[E] * RPM,
            w[D] * RPM,
            w[S1] * RPM,
            w[S2] * RPM,
            pt.engine.actual_torque_nm,
            dl.clutch_torque[0],
            dl.clutch_torque[1],
            cmd.cl1_roller_cmd_mm,
            cmd.cl2_roller_cmd_mm,
            pt.roller_mm[0],
            pt.roller_mm[1],
            pt.cams[0].engaged,
            pt.cams[1].engaged,
            drv.pedal_pct,
            drv.brake_pct,
            pt.friction[0].temp_c,
            pt.friction[1].temp_c,
            cmd.torque_req_mode,
            cmd.torque_req_nm,
            1.0 if pt.engine.stalled else 0.0,
        )


# ---------------------------------------------------------------------- both, in threads
def run_realtime_closed_loop(
    cfg: dict,
    scenario: Scenario | str = "demo",
    duration_s: float | None = None,
    *,
    bus_options: dict | None = None,
    seed: int = 0,
    log_path: str | Path | None = None,
    trace_path: str | Path | None = None,
    rt_priority: int | None = None,
    plant_cycle_ms: float | None = None,
    plant_delay_s: float = 0.0,
    report=None,
) -> dict:
    """The plant and the TCU in real time, two threads, each with its own bus on one channel.

    ``bus_options`` are ``can.Bus`` keyword arguments (default: python-can ``virtual`` on a
    fresh channel name, so concurrent runs do not see each other). ``plant_delay_s`` starts
    the plant that much later than the TCU (the plant-missing case). ``log_path`` records the
    TCU's view of the bus (every frame it receives and sends) as a candump log. Returns
    ``{"tcu": stats summary, "plant": stats summary, "max_gear", "gear_changes",
    "tcu_node", "plant_node"}``. Ctrl-C stops both (the TCU commands the clutches open).
    """
    if isinstance(scenario, str):
        scenario = load_scenario(scenario)
    if duration_s is None:
        duration_s = scenario.duration_s
    opts = (
        dict(bus_options)
        if bus_options
        else {
            "interface": "virtual",
            "channel": f"rt-closed-loop-{next(_channel_ids)}",
        }
    )
    codec = FrameCodec()
    tcu_cfg = cfg
    plant_cfg = _copy_cfg(cfg)
    cycle_ms = plant_cycle_ms or cfg["tcu"]["cycle_ms"]
    tcu_bus = can.Bus(**opts, can_filters=filters_for(codec, "PLANT"))
    plant_bus = can.Bus(**opts, can_filters=filters_for(codec, "TCU"))
    log = CandumpWriter(log_path, channel=str(opts.get("channel", "can0"))) if log_path else None
    tcu = TcuNode(tcu_cfg, tcu_bus, codec=codec, log=log, rt_priority=rt_priority, report=report)
    plant = PlantRealtimeNode(
        plant_cfg,
        scenario,
        plant_bus,
        seed=seed,
        cycle_ms=cycle_ms,
        codec=codec,
        trace_path=trace_path,
        rt_priority=rt_priority,
    )
    results: dict = {}
    errors: list[BaseException] = []

    def run_tcu():
        try:
            results["tcu"] = tcu.run(duration_s)
        except BaseException as exc:  # noqa: BLE001 — reported to the caller
            errors.append(exc)
            plant.stop()

    def run_plant():
        try:
            if plant_delay_s > 0 and not _wait(tcu, plant_delay_s):
                results["plant"] = plant.stats.summary()
                return
            results["plant"] = plant.run(max(duration_s - plant_delay_s, 0.01))
        except BaseException as exc:  # noqa: BLE001
            errors.append(exc)
            tcu.stop()

    threads = [
        threading.Thread(target=run_tcu, name="tcu-rt", daemon=True),
        threading.Thread(target=run_plant, name="plant-rt", daemon=True),
    ]
    # Two threads share the GIL: a thread waking from its sleep waits for the other's
    # compute or for the switch interval (5 ms by default), whichever ends first.
    old_switch = sys.getswitchinterval()
    sys.setswitchinterval(min(old_switch, 0.0005))
    try:
        for th in threads:
            th.start()
        for th in threads:
            while th.is_alive():
                th.join(0.2)
    except KeyboardInterrupt:
        tcu.stop()
        plant.stop()
        for th in threads:
            th.join(2.0)
    finally:
        sys.setswitchinterval(old_switch)
        if log:
            log.stop()
        tcu_bus.shutdown()
        plant_bus.shutdown()
    if errors:
        raise errors[0]
    results.update(
        max_gear=tcu.max_gear,
        gear_changes=list(tcu.gear_changes),
        tcu_node=tcu,
        plant_node=plant,
    )
    return results


def _wait(tcu: TcuNode, seconds: float) -> bool:
    """Sleep ``seconds`` unless the TCU stops first; True if the time ran out normally."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if tcu.executive.stopping:
            return False
        time.sleep(min(0.05, end - time.monotonic()) if end > time.monotonic() else 0)
    return True


def _copy_cfg(cfg: dict) -> dict:
    import copy

    return copy.deepcopy(cfg)


# ---------------------------------------------------------------------- command line
def register(sub) -> None:
    p = sub.add_parser(
        "run",
        help="the plant alone on a CAN bus in real time (a HIL simulator for a TCU)",
        description="Run the simulated powertrain in real time on any python-can bus: it "
        "reads TCU_ACTUATOR_CMD and TCU_TORQUE_REQ and sends the plant's frames of "
        "dbc/dct.dbc at their periods while the scenario's driver drives. Without an "
        "actuator command the clutches stay open. Ends at --duration, at the scenario's "
        "end, or on Ctrl-C/SIGTERM.",
    )
    add_bus_options(p)
    p.add_argument("--scenario", default="demo", metavar="NAME|FILE", help="default: demo")
    p.add_argument(
        "--duration", type=float, metavar="S", help="seconds (default: the scenario's length)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise (default 0)")
    p.add_argument("--log", metavar="FILE", help="candump log of every frame sent and received")
    p.add_argument("--trace", metavar="FILE", help="CSV trace of the plant state every cycle")
    p.add_argument("--cycle-ms", type=float, default=10.0, help="real-time cycle (default 10 ms)")
    p.add_argument("--rt-priority", type=int, metavar="N", help="SCHED_FIFO priority if allowed")
    p.add_argument(
        "--wait-tcu",
        type=float,
        default=0.0,
        metavar="S",
        help="hold the scenario until the first TCU frame arrives (at most S seconds), "
        "so the driver does not start before the TCU is up (default 0: start at once)",
    )
    p.add_argument(
        "--phase-ms",
        type=float,
        metavar="MS",
        help="with --wait-tcu: start the plant's cycle MS ms after the TCU sends in its cycle "
        "(its frames of a steady cycle, a few cycles after its first), which "
        "sets where in the TCU's cycle the plant's frames arrive (both cycles run on the "
        "same period without drift, so the phase holds for the run). Plant frames that "
        "arrive just as the TCU reads its inputs are read in this cycle or the next as "
        "jitter decides; mid-cycle they are not (default: start at once)",
    )
    p.add_argument("--stats-json", metavar="FILE", help="write the timing statistics as JSON")
    p.add_argument("--quiet", action="store_true", help="no statistics line on exit")
    add_config_options(p)
    p.set_defaults(func=run)


def run(args) -> int:
    cfg = load_config(args.config, args.set)
    scenario = load_scenario(args.scenario)
    codec = FrameCodec()
    kw = bus_kwargs(args)
    bus = open_bus(kw, filters_for(codec, "TCU"), "plant-sim run")
    if bus is None:
        return 2
    channel = log_channel_name(kw)
    log = CandumpWriter(args.log, channel=channel) if args.log else None
    node = PlantRealtimeNode(
        cfg,
        scenario,
        bus,
        seed=args.seed,
        cycle_ms=args.cycle_ms,
        codec=codec,
        log=log,
        trace_path=args.trace,
        rt_priority=args.rt_priority,
    )
    if args.phase_ms is not None and not (args.wait_tcu > 0 and 0 <= args.phase_ms < 1000):
        print(
            "plant-sim run: --phase-ms needs --wait-tcu and a value in [0, 1000) ms",
            file=sys.stderr,
        )
        return 2
    stopped = []

    def on_signal(signum, _frame):
        stopped.append(signum)
        node.stop()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        start_at = None
        if args.wait_tcu > 0:
            first = _wait_for_first_frame(bus, args.wait_tcu, stopped)
            if first is None:
                print(
                    f"plant-sim run: no TCU frame within {args.wait_tcu:g} s; starting anyway",
                    file=sys.stderr,
                )
            elif args.phase_ms is not None:
                cycle_s = node.cycle_s
                anchor = _tcu_cycle_anchor(bus, first, cycle_s, stopped)
                start_at = anchor + args.phase_ms / 1000.0
                now = time.monotonic()
                if start_at < now:  # a whole number of cycles later: the same phase
                    start_at += math.ceil((now - start_at) / cycle_s) * cycle_s
        duration = args.duration if args.duration is not None else scenario.duration_s
        summary = node.run(duration, start_at)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if log:
            log.stop()
        bus.shutdown()
    summary["rejected_frames"] = node.node.rejected
    summary["vehicle_speed_kph"] = node.plant.vehicle_speed_mps * 3.6
    if not args.quiet:
        print(node.stats.format("plant-sim run"), file=sys.stderr)
    if args.stats_json:
        Path(args.stats_json).write_text(json.dumps(_finite(summary), indent=2) + "\n")
    return 0


def _wait_for_first_frame(bus: can.BusABC, timeout_s: float, stopped: list) -> float | None:
    """Block until a frame passes the bus's filters: its arrival on ``time.monotonic``, or
    None at the timeout or a signal."""
    end = time.monotonic() + timeout_s
    while not stopped:
        left = end - time.monotonic()
        if left <= 0:
            return None
        if bus.recv(min(left, 0.1)) is not None:
            return time.monotonic()
    return None


ANCHOR_CYCLES = 3.5


def _tcu_cycle_anchor(bus: can.BusABC, first: float, cycle_s: float, stopped: list) -> float:
    """When the TCU sends in its steady cycles: the arrival of the first frame of the last
    burst seen within ANCHOR_CYCLES cycles after its first frame. A TCU sends its frames
    together at the end of each cycle; its first cycle (start-up: first calls, cold caches,
    10-25 ms in UML) sends late, so the first frame alone says little about its cycle."""
    times = [first]
    end = first + ANCHOR_CYCLES * cycle_s
    while not stopped:
        left = end - time.monotonic()
        if left <= 0:
            break
        if bus.recv(left) is not None:
            times.append(time.monotonic())
    bursts = [b for a, b in zip(times, times[1:], strict=False) if b - a > 0.5 * cycle_s]
    return bursts[-1] if bursts else first


def _finite(d: dict) -> dict:
    import math

    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}
