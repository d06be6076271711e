"""Deterministic closed loop: plant and TCU in virtual time, every frame over a bus.

The plant is stepped at its own rate (config ``plant.step_ms``), the TCU every
``tcu.cycle_ms``. Every frame in both directions is encoded with the DBC codec, sent on the
in-process ``LockstepBus`` (a python-can ``BusABC``), logged, received and decoded on the
other side with its virtual timestamp. No wall clock is read inside the loop.
"""

from __future__ import annotations

import csv
import itertools
import math
import os
import tempfile
import time
from array import array
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from plant_sim.can_node import PlantCanNode
from plant_sim.driveline import S1, S2, D, E
from plant_sim.powertrain import RPM, Powertrain
from plant_sim.scenario import Scenario
from plant_sim.vehicle_setup import vehicle_for
from tcu.can_inputs import CanInputs
from tcu.can_outputs import output_signals
from tcu.controller import Controller
from tcu.network.candump_log import CandumpWriter
from tcu.network.frame_codec import FrameCodec
from tcu.network.lockstep_bus import LockstepBus
from tcu.network.periodic_sender import PeriodicSender

TRACE_COLUMNS = (
    "t_s",
    "vehicle_speed_kph",
    "vehicle_accel_mps2",
    "engine_speed_rpm",
    "drum_speed_rpm",
    "shaft1_speed_rpm",
    "shaft2_speed_rpm",
    "engine_torque_nm",
    "output_torque_nm",
    "cl1_torque_nm",
    "cl2_torque_nm",
    "cl1_capacity_nm",
    "cl2_capacity_nm",
    "cl1_torque_est_nm",
    "cl2_torque_est_nm",
    "cl1_torque_target_nm",
    "cl2_torque_target_nm",
    "cl1_roller_cmd_mm",
    "cl2_roller_cmd_mm",
    "cl1_roller_mm",
    "cl2_roller_mm",
    "cl1_locked",
    "cl2_locked",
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
    "cl1_temp_c",
    "cl2_temp_c",
    "cl1_temp_est_c",
    "cl2_temp_est_c",
    "mu1",
    "mu2",
    "mu_corr1",
    "mu_corr2",
    "torque_req_mode",
    "torque_req_nm",
    "torque_req_fast",
    "stalled",
    "drive_mode",
    "dtc_count",
)

_channel_ids = itertools.count()


def _mapped_trace(spill) -> dict[str, np.ndarray]:
    """The spilled rows as one read-only column per TRACE_COLUMNS entry (file-backed).

    Only whole rows count: an interrupt inside a write can leave a partial one.
    """
    width = len(TRACE_COLUMNS)
    spill.flush()
    n_rows = os.fstat(spill.fileno()).st_size // (8 * width)
    if n_rows == 0:
        table = np.zeros((0, width))
    else:
        table = np.memmap(spill, dtype=np.float64, mode="r", shape=(n_rows, width))
    spill.close()  # the mapping keeps the (already unlinked) file's pages
    return {c: table[:, i] for i, c in enumerate(TRACE_COLUMNS)}


@dataclass
class RunResult:
    trace: dict[str, np.ndarray]  # one read-only column per TRACE_COLUMNS entry
    sim_duration_s: float
    wall_s: float
    frames: int
    interrupted: bool = False
    plant: Powertrain | None = None
    controller: Controller | None = None
    events: list = field(default_factory=list)


class LockstepRunner:
    def __init__(
        self,
        cfg: dict,
        scenario: Scenario,
        seed: int = 0,
        bus_log: Path | None = None,
        trace_csv: Path | None = None,
        codec: FrameCodec | None = None,
    ):
        self.cfg = cfg
        self.scenario = scenario
        self.codec = codec or FrameCodec()
        self.plant, self.sensors, self.driver = vehicle_for(cfg, scenario, seed)
        self.controller = Controller(cfg)
        self.tcu_inputs = CanInputs(self.codec)
        self.plant_node = PlantCanNode(self.codec)
        channel = f"lockstep-{next(_channel_ids)}"
        self.plant_bus = LockstepBus(channel=channel)
        self.tcu_bus = LockstepBus(channel=channel)
        self.plant_tx = PeriodicSender(self.codec, "PLANT", "vcan0")
        self.tcu_tx = PeriodicSender(self.codec, "TCU", "vcan0")
        self.log = CandumpWriter(bus_log) if bus_log else None
        self.trace_path = trace_csv
        self.progress = None  # callable(t, duration) for long runs
        self.faults = None  # plant_sim.fault_injection.FaultInjector

    def run(self, duration_s: float) -> RunResult:
        cfg = self.cfg
        dt = cfg["plant"]["step_ms"] / 1000.0
        cycle = cfg["tcu"]["cycle_ms"] / 1000.0
        per_cycle = max(1, round(cycle / dt))
        n_steps = int(round(duration_s / dt))
        # The trace goes to disk as it is made (raw float64 rows, a block at a time) and is
        # mapped back at the end, so a run's memory does not grow with its length.
        spill = tempfile.TemporaryFile(prefix="lockstep-trace-", suffix=".f64")  # noqa: SIM115
        rows: list[tuple] = []

        def flush_rows() -> None:
            if rows:
                spill.write(array("d", itertools.chain.from_iterable(rows)))
                rows.clear()

        csv_fh = open(self.trace_path, "w", newline="") if self.trace_path else None  # noqa: SIM115
        # The same text csv.writer writes (excel dialect: "," and "\r\n"; no field of a
        # number needs quoting) with each value as f"{v:.6g}", formatted in one operation.
        row_fmt = ",".join(["%.6g"] * len(TRACE_COLUMNS)) + "\r\n"
        csv_write = csv_fh.write if csv_fh else None
        if csv_fh:
            csv.writer(csv_fh).writerow(TRACE_COLUMNS)
        pt, ctl = self.plant, self.controller
        tcu_ids = {m.frame_id for m in self.codec.sent_by("TCU")}
        drv_in = self.driver.step(0.0, 0.0, 0.0, cycle)
        out = None
        frames = 0
        wall0 = time.perf_counter()
        interrupted = False
        sensor_signals = None
        k = 0
        plant_tx, tcu_tx = self.plant_tx, self.tcu_tx
        plant_next_due = plant_tx.next_due
        plant_bus, tcu_bus = self.plant_bus, self.tcu_bus
        plant_q = plant_bus._queue  # what plant_bus.drain() empties
        plant_feed = self.plant_node.feed
        plant_commands = self.plant_node.commands
        tcu_feed = self.tcu_inputs.feed
        tcu_inputs = self.tcu_inputs.inputs
        sensors_frames = self.sensors.frames
        send = self._send
        pt_step = pt.step
        ctl_step = ctl.step
        driver_step = self.driver.step
        row_of = self._row
        # Earliest next-due time of the plant's messages: the same test as
        # ``any(t + 1e-9 >= nd for nd in next_due.values())``, kept up to date after due().
        plant_due = -math.inf
        same_commands = self.plant_node.same_commands
        run_plant = pt.run
        try:
            k = 0
            while k < n_steps:
                t = k * dt
                faults = self.faults
                if faults:
                    faults.plant_step(t, self)
                    for msg in faults.due(t):
                        send(
                            plant_bus if msg.arbitration_id not in tcu_ids else tcu_bus,
                            msg,
                            t,
                            inject=False,
                        )
                # Plant publishes whatever is due now.
                if sensor_signals is None or t + 1e-9 >= plant_due:
                    sensor_signals = sensors_frames(pt, drv_in)
                    for msg in plant_tx.due(t, sensor_signals):
                        frames += send(plant_bus, msg, t)
                    plant_due = min(plant_next_due.values()) if plant_next_due else math.inf
                if k % per_cycle == 0:
                    for msg in tcu_bus.drain():
                        tcu_feed(msg.arbitration_id, msg.data, msg.timestamp)
                    out = ctl_step(tcu_inputs(t), t)
                    for msg in tcu_tx.due(t, output_signals(out)):
                        frames += send(tcu_bus, msg, t)
                    drv_in = driver_step(t, pt.vehicle_speed_mps * 3.6, pt.accel_mps2, cycle)
                    row = row_of(t, out, drv_in)
                    rows.append(row)
                    if len(rows) >= 256:
                        flush_rows()
                    if csv_write:
                        csv_write(row_fmt % row)
                    if self.progress and k % (per_cycle * 500) == 0:
                        self.progress(t, duration_s)
                if plant_q:
                    for msg in plant_bus.drain():
                        plant_feed(msg.arbitration_id, msg.data, msg.timestamp)
                # Up to the next TCU cycle nothing but the plant acts, unless a plant frame
                # falls due, a command times out or faults act on every step: then the
                # plant's steps run in one call (the same steps, in compiled code). Both
                # conditions only ever switch on as t grows, so checking the last step
                # covers those between.
                k_last = min(n_steps, k - k % per_cycle + per_cycle) - 1
                t_last = k_last * dt
                if (
                    k_last > k
                    and not faults
                    and t_last + 1e-9 < plant_due
                    and same_commands(t, t_last)
                ):
                    run_plant(plant_commands(t), drv_in, dt, k_last - k + 1)
                    k = k_last + 1
                else:
                    pt_step(plant_commands(t), drv_in, dt)
                    k += 1
        except KeyboardInterrupt:
            interrupted = True
        finally:
            flush_rows()
            trace = _mapped_trace(spill)
            if csv_fh:
                csv_fh.close()
            if self.log:
                self.log.stop()
            self.plant_bus.shutdown()
            self.tcu_bus.shutdown()
        wall = time.perf_counter() - wall0
        return RunResult(
            trace,
            min(k + 1, n_steps) * dt,  # an interrupted step counts, as it always did
            wall,
            frames,
            interrupted,
            pt,
            ctl,
            list(self.driver.events),
        )

    def _send(self, bus: LockstepBus, msg, t: float, inject: bool = True) -> int:
        """Put a frame on the bus (through the fault injector) and in the log."""
        msgs = self.faults.on_frame(msg, t) if (inject and self.faults) else (msg,)
        for m in msgs:
            bus.send(m)
            if self.log:
                self.log.write(t, m.arbitration_id, m.data)
        return len(msgs)

    def _row(self, t, out, drv) -> tuple:
        pt = self.plant
        dl = pt.driveline
        w = dl.omega
        s = self.controller.shift
        return (
            t,
            pt.vehicle_speed_mps * 3.6,
            pt.accel_mps2,
            w[E] * RPM,
            w[D] * RPM,
            w[S1] * RPM,
            w[S2] * RPM,
            pt.engine.actual_torque_nm,
            pt.halfshaft_torque_nm(),
            dl.clutch_torque[0],
            dl.clutch_torque[1],
            pt.capacity[0],
            pt.capacity[1],
            out.cl1_torque_est_nm,
            out.cl2_torque_est_nm,
            out.cl1_torque_target_nm,
            out.cl2_torque_target_nm,
            out.cl1_roller_cmd_mm,
            out.cl2_roller_cmd_mm,
            pt.roller_mm[0],
            pt.roller_mm[1],
            float(dl.locked[0]),
            float(dl.locked[1]),
            pt.cams[0].engaged,
            pt.cams[1].engaged,
            out.current_gear,
            out.target_gear,
            s.from_gear if s else 0,
            s.to_gear if s else 0,
            int(out.phase),
            int(out.shift_type),
            drv.pedal_pct,
            drv.brake_pct,
            pt.friction[0].temp_c,
            pt.friction[1].temp_c,
            out.cl1_temp_est_c,
            out.cl2_temp_est_c,
            pt.mu[0],
            pt.mu[1],
            out.mu_correction[0],
            out.mu_correction[1],
            out.torque_req_mode,
            out.torque_req_nm,
            1.0 if out.torque_req_fast else 0.0,
            1.0 if pt.engine.stalled else 0.0,
            int(out.drive_mode),
            out.dtc_count,
        )
