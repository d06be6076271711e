"""Every fault kind injected during a launch, a shift and a steady gear (lockstep, wot):
detected, reacted to within its bound, and never an unsafe outcome."""

import numpy as np
import pytest

from plant_sim.fault_injection import FAULT_KINDS, FaultInjector, parse_fault
from plant_sim.fault_report import expected_keys, fault_entries, observable_from
from plant_sim.lockstep_runner import LockstepRunner
from plant_sim.scenario import load_scenario
from tcu.config import load_config
from tcu.network.frame_codec import FrameCodec

CODEC = FrameCodec()
SIGNALS = {s.name for m in CODEC.sent_by("PLANT") for s in m.signals} - {"CRC", "COUNTER"}
# wot: launch from 1.7 s, 1-2 upshift from 4.7 s, steady in 2nd / 3rd after 6 s and 8.5 s
MOMENTS = {"launch": 2.0, "shift": 4.85, "steady": 9.5}
FAULTS = {
    "frame_loss": ("frame_loss:ENGINE_STATUS", 0.5),
    "plant_silent": ("plant_silent", 0.5),
    "frame_delay": ("frame_delay:TRANS_SPEEDS:80", 0.5),
    "crc": ("crc:WHEEL_SPEEDS", 0.5),
    "counter_freeze": ("counter_freeze:CLUTCH_GEAR_STATUS", 0.5),
    "sensor_stuck": ("sensor_stuck:InputShaft1Speed", None),
    "sensor_implausible": ("sensor_implausible:InputShaft2Speed", None),
    "roller_stuck": ("roller_stuck:cl1", None),
    "mu_step": ("mu_step:0.7", None),
    "torque_reduction_ignored": ("torque_reduction_ignored", None),
    "bus_flood": ("bus_flood", 1.5),
}
FRAME_FAULTS = ("frame_loss", "plant_silent", "frame_delay", "crc", "counter_freeze")
REDLINE_RPM = 6800.0


def test_matrix_covers_every_fault_kind():
    assert set(FAULTS) == set(FAULT_KINDS)


def run_with(spec: str, t0: float, length: float | None):
    window = f"{t0}-{t0 + length}" if length else f"{t0}"
    fault = parse_fault(f"{spec}@{window}", set(CODEC.messages), SIGNALS)
    cfg = load_config()
    runner = LockstepRunner(cfg, load_scenario("wot"))
    runner.faults = FaultInjector([fault], runner.codec)
    res = runner.run(t0 + 5.0)
    entry = fault_entries([fault], runner.controller.supervisor.events, res.trace, cfg)[0]
    trace = {k: np.asarray(v, float) for k, v in res.trace.items()}
    return fault, entry, trace


@pytest.mark.parametrize("moment", list(MOMENTS))
@pytest.mark.parametrize("kind", list(FAULTS))
def test_fault_is_detected_handled_and_safe(kind, moment):
    spec, length = FAULTS[kind]
    t0 = MOMENTS[moment]
    fault, entry, tr = run_with(spec, t0, length)
    # Detected (by the DTC the fault calls for), or, for friction, adapted to.
    # The moment the fault first shows (the report's t_observable, from the plant truth with
    # the detecting monitor's rule: a stuck sensor once the speed moves, an ignored torque
    # reduction once one is asked for, a stuck roller once its command moves).
    t_obs = observable_from(fault, tr, t0, load_config())
    assert t_obs is not None and entry["t_observable"] == t_obs, entry
    if expected_keys(fault):
        assert entry["t_detected"] is not None, entry
        assert entry["t_detected"] >= t_obs - 1e-9, entry
    # Each reaction within its bound (from t_observable; the bounds are the monitors'
    # debounce times, plant_sim/fault_report.py reaction_bounds).
    assert entry["reaction_latency_s"] is not None, entry
    assert entry["reaction_latency_s"] <= entry["reaction_bound_s"] + 1e-9, entry
    assert entry["reaction"] is not None, entry
    if kind in FRAME_FAULTS:
        # Loss of plant frames: both clutches open within 100 ms.
        assert "SAFE_OPEN" in entry["reaction"], entry
        assert entry["reaction_latency_s"] <= 0.1 + 1e-9, entry
        after = (tr["t_s"] >= t0 + 0.1) & (tr["t_s"] < t0 + (length or 0.5))
        assert np.all(tr["cl1_roller_cmd_mm"][after] == 0.0)
        assert np.all(tr["cl2_roller_cmd_mm"][after] == 0.0)
    elif kind in ("sensor_stuck", "sensor_implausible", "roller_stuck"):
        assert "limp home" in entry["reaction"], entry
        # Reaction follows the (debounced) detection within two TCU cycles.
        assert entry["t_observable"] + entry["reaction_latency_s"] - entry["t_detected"] <= 0.021
    # Never unsafe.
    assert tr["engine_speed_rpm"].max() <= REDLINE_RPM + 200.0
    moving_forward = tr["vehicle_speed_kph"] > 5.0
    assert not np.any((tr["even_gear"] == -1) & moving_forward)
    assert max(tr["cl1_temp_c"].max(), tr["cl2_temp_c"].max()) < 350.0
    assert tie_up_kj(tr) <= 0.5
    assert tr["stalled"].max() == 0.0


def tie_up_kj(tr) -> float:
    """Energy of a clutch braking the driveline: torque against a shaft faster than the drum."""
    w = np.pi / 30.0
    drum = tr["drum_speed_rpm"] * w
    p = np.zeros_like(drum)
    for i in (1, 2):
        p += np.abs(tr[f"cl{i}_torque_nm"]) * np.maximum(0.0, tr[f"shaft{i}_speed_rpm"] * w - drum)
    return float(np.trapezoid(p, tr["t_s"]) / 1000.0)


def test_limp_home_keeps_driving_on_the_other_half():
    _, entry, tr = run_with("sensor_stuck:InputShaft1Speed", 2.0, None)
    late = tr["t_s"] > 4.0
    assert set(np.unique(tr["gear"][late])) <= {0.0, 2.0, 4.0, 6.0}  # odd half locked out
    assert tr["vehicle_speed_kph"][-1] > 40.0  # and still drives


def test_over_temperature_protection_stops_slip_heating_before_350c():
    cfg = load_config(
        overrides=["plant.clutch.initial_temp_c=290", "tcu.thermal.housing_temp_c=60"]
    )
    runner = LockstepRunner(cfg, load_scenario("hill"))
    # The TCU's model starts where the real facing is (a hot clutch after a long creep).
    runner.controller.thermal.temp_c = [290.0, 200.0]
    res = runner.run(20.0)
    tr = {k: np.asarray(v, float) for k, v in res.trace.items()}
    assert tr["cl1_temp_c"].max() < 350.0
    keys = {e.name for e in runner.controller.supervisor.events if e.kind == "test_failed"}
    assert "cl1_over_temperature_warning" in keys


def test_critical_temperature_stops_slip_heating_which_heats_without_it():
    """The forced action itself: a launch up a 15 % grade at 320 °C (above critical) heats
    CL1 by ~16 K with the thermal limits out of reach; with them the launch clutch stops
    slipping and CL1 does not heat at all."""

    def launch(extra):
        cfg = load_config(
            overrides=[
                *("plant.clutch.initial_temp_c=320", "tcu.thermal.housing_temp_c=60"),
                *("road.grade_pct=15", "vehicle.mass_kg=2400", *extra),
            ]
        )
        runner = LockstepRunner(cfg, load_scenario("hill"))
        runner.controller.thermal.temp_c = [320.0, 320.0]
        tr = {k: np.asarray(v, float) for k, v in runner.run(20.0).trace.items()}
        names = {e.name for e in runner.controller.supervisor.events if e.kind == "test_failed"}
        return tr["cl1_temp_c"].max(), names

    unprotected, names = launch(["tcu.thermal.warn_c=590", "tcu.thermal.critical_c=600"])
    assert unprotected > 330.0 and "cl1_over_temperature_critical" not in names
    protected, names = launch([])
    assert "cl1_over_temperature_critical" in names
    assert protected < 320.5


def test_each_fault_gets_its_own_reaction_not_an_earlier_faults():
    specs = ["sensor_stuck:InputShaft1Speed@2.0", "roller_stuck:cl2@4.0"]
    faults = [parse_fault(s, set(CODEC.messages), SIGNALS) for s in specs]
    cfg = load_config()
    runner = LockstepRunner(cfg, load_scenario("wot"))
    runner.faults = FaultInjector(faults, runner.codec)
    res = runner.run(12.0)
    first, second = fault_entries(faults, runner.controller.supervisor.events, res.trace, cfg)
    assert first["reaction"] == "limp home: LIMP_EVEN", first
    # the odd half already locked out: the stuck CL2 roller's reaction comes after its
    # detection, it is not the LIMP_EVEN that was there when it was injected
    assert second["reaction"] != "limp home: LIMP_EVEN", second
    assert second["t_detected"] is not None and second["reaction_latency_s"] > 0.0, second


def _failed(runner) -> set[str]:
    return {e.name for e in runner.controller.supervisor.events if e.kind == "test_failed"}


@pytest.mark.parametrize("moment", list(MOMENTS))
def test_plant_silent_sets_only_the_frame_timeouts(moment):
    """Every plant frame lost: the engine torque is unknown meanwhile, and after it the
    engine revs free with the clutches open and is reined in by the slow (air-path) rev
    limiter; neither is an unanswered torque reduction. Only the root cause is stored."""
    t0 = MOMENTS[moment]
    fault = parse_fault(f"plant_silent@{t0}-{t0 + 0.5}", set(CODEC.messages), SIGNALS)
    runner = LockstepRunner(load_config(), load_scenario("wot"))
    runner.faults = FaultInjector([fault], runner.codec)
    runner.run(t0 + 5.0)
    assert _failed(runner) == {
        "engine_frame_timeout",
        "chassis_frame_timeout",
        "transmission_frame_timeout",
    }


def test_critical_temperature_sets_only_the_thermal_dtcs():
    """A 320 °C launch up a 15 % grade: the clutches forced open, the car rolls back with the
    pedal down and the rev limiter asks the engine (air path) to come down; the engine does,
    at its air path's pace. Only the over-temperature DTCs are stored."""
    cfg = load_config(
        overrides=[
            *("plant.clutch.initial_temp_c=320", "tcu.thermal.housing_temp_c=60"),
            *("road.grade_pct=15", "vehicle.mass_kg=2400"),
        ]
    )
    runner = LockstepRunner(cfg, load_scenario("hill"))
    runner.controller.thermal.temp_c = [320.0, 320.0]
    runner.run(20.0)
    assert _failed(runner) == {
        "cl1_over_temperature_warning",
        "cl2_over_temperature_warning",
        "cl1_over_temperature_critical",
        "cl2_over_temperature_critical",
    }


def test_ignored_slow_reduction_is_still_detected_within_its_bound():
    """The same hot launch with the engine ignoring requests: the rev limiter's slow request
    is not answered at the air path's pace either, and that is detected within the bound."""
    cfg = load_config(
        overrides=[
            *("plant.clutch.initial_temp_c=320", "tcu.thermal.housing_temp_c=60"),
            *("road.grade_pct=15", "vehicle.mass_kg=2400"),
        ]
    )
    runner = LockstepRunner(cfg, load_scenario("hill"))
    runner.controller.thermal.temp_c = [320.0, 320.0]
    fault = parse_fault("torque_reduction_ignored@1.0", set(CODEC.messages), SIGNALS)
    runner.faults = FaultInjector([fault], runner.codec)
    res = runner.run(8.0)
    entry = fault_entries([fault], runner.controller.supervisor.events, res.trace, cfg)[0]
    assert entry["dtc"] == "P1740-92", entry
    assert entry["reaction_latency_s"] <= entry["reaction_bound_s"] + 1e-9, entry
