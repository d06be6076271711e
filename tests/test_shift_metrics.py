"""Shift / launch quality metrics on synthetic traces with known answers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tcu.analysis import shift_metrics as sm
from tcu.analysis.run_plots import write_plots

DT = 0.001
RPM = 2.0 * math.pi / 60.0


def times(t_total: float, dt: float = DT) -> np.ndarray:
    return np.round(np.arange(int(round(t_total / dt)) + 1) * dt, 9)


def piecewise(t: np.ndarray, knots: list[tuple[float, float]]) -> np.ndarray:
    """Piecewise-linear signal through (time, value) knots, held constant outside."""
    kt, kv = zip(*knots, strict=True)
    return np.interp(t, kt, kv)


def between(t: np.ndarray, a: float, b: float) -> np.ndarray:
    return (t >= a - 1e-9) & (t < b - 1e-9)


def base_trace(t: np.ndarray) -> dict[str, np.ndarray]:
    z = np.zeros_like(t)
    return {
        "t_s": t,
        "vehicle_speed_kph": z + 30.0,
        "vehicle_accel_mps2": z.copy(),
        "engine_speed_rpm": z + 3000.0,
        "drum_speed_rpm": z + 3000.0,
        "shaft1_speed_rpm": z + 3000.0,
        "shaft2_speed_rpm": z + 1860.0,
        "engine_torque_nm": z + 100.0,
        "output_torque_nm": z.copy(),
        "cl1_torque_nm": z.copy(),
        "cl2_torque_nm": z.copy(),
        "cl1_capacity_nm": z + 300.0,
        "cl2_capacity_nm": z.copy(),
        "cl1_locked": z.copy(),
        "cl2_locked": z.copy(),
        "cl1_torque_est_nm": z.copy(),
        "cl2_torque_est_nm": z.copy(),
        "odd_gear": z + 1,
        "even_gear": z + 2,
        "gear": z + 1,
        "target_gear": z + 1,
        "shift_from": z.copy(),
        "shift_to": z.copy(),
        "tcu_phase": z + sm.LOCKED,
        "shift_type": z.copy(),
        "stalled": z.copy(),
    }


def upshift_trace(t_total: float = 4.0, lock_at: float | None = 1.9) -> dict[str, np.ndarray]:
    """1→2 power-on upshift: decision at 1.0 s, prep 1.0-1.2, torque phase 1.2-1.4, inertia
    1.4-1.8, lock-up 1.8-2.0; CL1 torque 100 Nm until 1.6 s then 0; CL2 locks at `lock_at`."""
    t = times(t_total)
    tr = base_trace(t)
    phase = tr["tcu_phase"]
    for a, b, code in ((1.0, 1.2, 4), (1.2, 1.4, 5), (1.4, 1.8, 6), (1.8, 2.0, 7)):
        phase[between(t, a, b)] = code
    shift = between(t, 1.0, 2.0)
    tr["shift_from"][shift] = 1
    tr["shift_to"][shift] = 2
    tr["shift_type"][shift] = 1
    tr["target_gear"][t >= 1.0 - 1e-9] = 2
    tr["gear"][t >= 2.0 - 1e-9] = 2
    tr["cl1_locked"][t < 1.4 - 1e-9] = 1
    if lock_at is not None:
        tr["cl2_locked"][t >= lock_at - 1e-9] = 1
    tr["cl1_torque_nm"][t < 1.6 - 1e-9] = 100.0
    return tr


# --- shift detection ------------------------------------------------------------------------


def test_single_upshift_detection_and_phase_times():
    rep = sm.compute_report(upshift_trace())
    assert len(rep["shifts"]) == 1
    sh = rep["shifts"][0]
    assert (sh["from"], sh["to"], sh["type"]) == (1, 2, "power_on_upshift")
    assert sh["t_start"] == pytest.approx(1.0)
    assert sh["t_end"] == pytest.approx(1.9)
    assert sh["duration_s"] == pytest.approx(0.9)
    assert sh["torque_phase_s"] == pytest.approx(0.2, abs=1e-9)
    assert sh["inertia_phase_s"] == pytest.approx(0.4, abs=1e-9)
    assert sh["completed"] is True
    assert rep["summary"]["n_shifts"] == 1
    assert rep["sources"]["t_end"] == "clutch_lock"
    json.dumps(rep)  # JSON-serialisable


def test_offgoing_torque_must_be_released_before_t_end():
    tr = upshift_trace(lock_at=1.5)  # CL2 locked from 1.5 but CL1 still carries 100 Nm to 1.6
    sh = sm.compute_report(tr)["shifts"][0]
    assert sh["t_end"] == pytest.approx(1.6)


def test_incomplete_shift_ends_when_tcu_leaves_shift_phases():
    sh = sm.compute_report(upshift_trace(lock_at=None))["shifts"][0]
    assert sh["completed"] is False
    assert sh["t_end"] == pytest.approx(2.0)


def test_late_lock_within_timeout_counts_but_not_after():
    sh = sm.compute_report(upshift_trace(lock_at=2.8))["shifts"][0]
    assert sh["completed"] is True and sh["t_end"] == pytest.approx(2.8)
    sh = sm.compute_report(upshift_trace(lock_at=3.2))["shifts"][0]
    assert sh["completed"] is False and sh["t_end"] == pytest.approx(2.0)


def test_chained_skip_shift_6_5_4_gives_two_shifts():
    t = times(3.0)
    tr = base_trace(t)
    phase = tr["tcu_phase"]
    spans = [
        (1.0, 1.1, 4, 6, 5),
        (1.1, 1.4, 6, 6, 5),
        (1.4, 1.5, 5, 6, 5),
        (1.5, 1.6, 7, 6, 5),
        (1.6, 1.7, 4, 5, 4),
        (1.7, 2.0, 6, 5, 4),
        (2.0, 2.1, 5, 5, 4),
        (2.1, 2.2, 7, 5, 4),
    ]
    for a, b, code, frm, to in spans:
        m = between(t, a, b)
        phase[m] = code
        tr["shift_from"][m] = frm
        tr["shift_to"][m] = to
        tr["shift_type"][m] = 2
    tr["cl2_locked"][(t < 1.1 - 1e-9) | (t >= 2.15 - 1e-9)] = 1
    tr["cl1_locked"][between(t, 1.55, 1.75)] = 1
    tr["cl2_torque_nm"][t < 1.3 - 1e-9] = 50.0
    tr["cl1_torque_nm"][between(t, 1.3, 1.9)] = 50.0
    shifts = sm.compute_report(tr)["shifts"]
    assert [(s["from"], s["to"]) for s in shifts] == [(6, 5), (5, 4)]
    assert [s["type"] for s in shifts] == ["power_on_downshift"] * 2
    assert shifts[0]["t_start"] == pytest.approx(1.0)
    assert shifts[0]["t_end"] == pytest.approx(1.55)
    assert shifts[0]["torque_phase_s"] == pytest.approx(0.1, abs=1e-9)
    assert shifts[0]["inertia_phase_s"] == pytest.approx(0.3, abs=1e-9)
    assert shifts[1]["t_start"] == pytest.approx(1.6)
    assert shifts[1]["t_end"] == pytest.approx(2.15)
    assert all(s["completed"] for s in shifts)


def test_shift_type_inferred_when_column_missing():
    tr = upshift_trace()
    del tr["shift_type"]
    tr["engine_torque_nm"][:] = -20.0
    assert sm.compute_report(tr)["shifts"][0]["type"] == "power_off_upshift"


# --- metric values --------------------------------------------------------------------------


def test_upshift_flare_exactly_80_rpm():
    tr = upshift_trace()
    t = tr["t_s"]
    bump = piecewise(t, [(1.45, 0.0), (1.5, 80.0), (1.55, 0.0)])
    early = piecewise(t, [(0.4, 0.0), (0.5, 300.0), (0.6, 0.0)])  # before t_start: ignored
    tr["engine_speed_rpm"] = tr["shaft1_speed_rpm"] + bump + early
    assert sm.compute_report(tr)["shifts"][0]["engine_flare_rpm"] == pytest.approx(80.0)
    tr["engine_speed_rpm"] = tr["shaft1_speed_rpm"] - 5.0  # never above: 0
    assert sm.compute_report(tr)["shifts"][0]["engine_flare_rpm"] == 0.0


def test_downshift_flare_exactly_80_rpm_after_reaching_target():
    t = times(3.0)
    tr = base_trace(t)
    m = between(t, 1.0, 2.0)
    tr["tcu_phase"][m] = sm.INERTIA_PHASE
    tr["shift_from"][m], tr["shift_to"][m], tr["shift_type"][m] = 3, 2, 2
    tr["shaft1_speed_rpm"][:] = 2000.0
    tr["shaft2_speed_rpm"][:] = 2500.0
    # engine starts 500 rpm below the target shaft (negative difference must not count),
    # overshoots it by 80 rpm, settles on it.
    tr["engine_speed_rpm"] = piecewise(t, [(1.2, 2000.0), (1.5, 2580.0), (1.7, 2500.0)])
    tr["cl1_locked"][t < 1.2 - 1e-9] = 1
    tr["cl2_locked"][t >= 1.8 - 1e-9] = 1
    sh = sm.compute_report(tr)["shifts"][0]
    assert sh["t_end"] == pytest.approx(1.8)
    assert sh["engine_flare_rpm"] == pytest.approx(80.0)
    # a flare in the 0.2 s tail after t_end counts, one later does not
    tr["engine_speed_rpm"] += piecewise(t, [(1.85, 0), (1.9, 120.0), (1.95, 0)])
    tr["engine_speed_rpm"] += piecewise(t, [(2.1, 0), (2.15, 500.0), (2.2, 0)])
    assert sm.compute_report(tr)["shifts"][0]["engine_flare_rpm"] == pytest.approx(120.0)
    tr["engine_speed_rpm"] = piecewise(t, [(1.0, 2000.0), (1.5, 2450.0)])  # never reaches
    assert sm.compute_report(tr)["shifts"][0]["engine_flare_rpm"] == 0.0


def test_tie_up_known_integral():
    tr = upshift_trace()
    t = tr["t_s"]
    # shaft1 - drum: -100 rpm on 1.1-1.2 (forward slip, no tie-up), +100 rpm on 1.3-1.5
    # (reverse slip: tie-up), both with 10 ms ramps; CL1 carries 100 Nm until 1.6 s.
    slip = piecewise(t, [(1.09, 0), (1.1, -100), (1.2, -100), (1.21, 0)])
    slip += piecewise(t, [(1.29, 0), (1.3, 100), (1.5, 100), (1.51, 0)])
    tr["shaft1_speed_rpm"] = tr["drum_speed_rpm"] + slip
    expected_kj = 100.0 * (100.0 * 0.21 * RPM) / 1000.0
    sh = sm.compute_report(tr)["shifts"][0]
    assert sh["tie_up_kj"] == pytest.approx(expected_kj, rel=1e-6)


def test_clutch_energy_known_integral():
    tr = upshift_trace()
    t = tr["t_s"]
    tr["cl1_torque_nm"][:] = np.where(t < 1.6 - 1e-9, 50.0, 0.0)
    tr["shaft1_speed_rpm"] = tr["drum_speed_rpm"] - piecewise(
        t, [(1.19, 0), (1.2, 200), (1.4, 200), (1.41, 0)]
    )
    tr["shaft2_speed_rpm"] = tr["drum_speed_rpm"] - 500.0
    tr["cl2_torque_nm"] = piecewise(t, [(1.0, 0.0), (1.9, 200.0)])
    e1 = 50.0 * 200.0 * 0.21 * RPM
    e2 = 500.0 * RPM * 0.5 * 200.0 * 0.9
    sh = sm.compute_report(tr)["shifts"][0]
    assert sh["clutch_energy_kj"] == pytest.approx((e1 + e2) / 1000.0, rel=1e-6)
    assert sh["tie_up_kj"] == 0.0  # only forward slip


@pytest.mark.parametrize(
    "baseline, dip_to, expected",
    [(300.0, 210.0, 30.0), (-100.0, -40.0, 60.0), (-100.0, 20.0, 120.0), (5.0, -50.0, 0.0)],
)
def test_torque_hole(baseline, dip_to, expected):
    tr = upshift_trace()
    t = tr["t_s"]
    d = dip_to - baseline
    tr["output_torque_nm"] = baseline + piecewise(t, [(1.2, 0), (1.4, d), (1.6, d), (1.7, 0)])
    assert sm.compute_report(tr)["shifts"][0]["torque_hole_pct"] == pytest.approx(expected)


def test_torque_hole_reference_is_post_shift_mean():
    tr = upshift_trace()  # t_end = 1.9: reference over 2.1-2.4
    t = tr["t_s"]
    tr["output_torque_nm"] = np.where(t < 2.1 - 1e-9, 200.0, 400.0)
    # M = 400, min over [1.0, 1.9] = 200 -> 50 %
    assert sm.compute_report(tr)["shifts"][0]["torque_hole_pct"] == pytest.approx(50.0)


def test_peak_jerk_of_acceleration_step():
    tr = upshift_trace()
    t = tr["t_s"]
    tr["vehicle_accel_mps2"] = np.where(t >= 1.5, 1.0, 0.0)
    tr["vehicle_accel_mps2"] += np.where(t >= 2.5, 3.0, 0.0)  # after t_end + 0.5 s: ignored
    # a 1 m/s² step through a 50 ms moving average ramps over 50 ms: 20 m/s³
    assert sm.compute_report(tr)["shifts"][0]["peak_jerk_mps3"] == pytest.approx(20.0)
    tr["vehicle_accel_mps2"] = np.where(t >= 2.38, -1.0, 0.0)  # inside the 0.5 s tail
    assert sm.compute_report(tr)["shifts"][0]["peak_jerk_mps3"] == pytest.approx(20.0)


def test_jerk_is_smoothed_with_50ms_moving_average():
    # 10 Hz sine, amplitude A = 0.5 m/s²: the raw derivative peaks at 2π·10·A = 31.4 m/s³;
    # after a W = 50 ms boxcar it peaks at 2A·sin(ωW/2)/W = 2A/W = 20 m/s³ (ωW/2 = π/2)
    tr = upshift_trace()
    t = tr["t_s"]
    tr["vehicle_accel_mps2"] = 0.5 * np.sin(2 * np.pi * 10.0 * t)
    assert sm.compute_report(tr)["shifts"][0]["peak_jerk_mps3"] == pytest.approx(20.0, rel=2e-3)


def test_jerk_non_uniform_sampling():
    rng = np.random.default_rng(1)
    t = np.cumsum(np.concatenate(([0.0], rng.uniform(0.001, 0.010, 1000))))
    accel = piecewise(t, [(1.3, 0.0), (1.5, 2.0)])  # 10 m/s³ ramp
    jerk = sm.jerk_mps3(t, accel, np.arange(1.0, 2.0, 0.001))
    assert np.max(np.abs(jerk)) == pytest.approx(10.0, rel=1e-9)
    tr = upshift_trace()
    resampled = {k: np.interp(t, tr["t_s"], v) for k, v in tr.items() if k != "t_s"}
    for k in ("tcu_phase", "shift_from", "shift_to", "shift_type", "cl1_locked", "cl2_locked"):
        resampled[k] = np.rint(resampled[k])
    resampled["t_s"] = t
    resampled["vehicle_accel_mps2"] = accel
    sh = sm.compute_report(resampled)["shifts"][0]
    assert sh["peak_jerk_mps3"] == pytest.approx(10.0, rel=1e-9)
    assert sh["t_start"] == pytest.approx(1.0, abs=0.011)


# --- launches -------------------------------------------------------------------------------


def launch_trace(creep_speed_kph: float = 0.0) -> dict[str, np.ndarray]:
    """Neutral 0-0.5, creep 0.5-1.5, launch 1.5-3.0, locked after; CL1 locks at 2.8 s."""
    t = times(5.0)
    tr = base_trace(t)
    tr["tcu_phase"] = np.select(
        [t < 0.5 - 1e-9, t < 1.5 - 1e-9, t < 3.0 - 1e-9], [0, 1, 2], sm.LOCKED
    ).astype(float)
    tr["vehicle_speed_kph"] = creep_speed_kph + piecewise(t, [(1.2, 0.0), (3.0, 12.0)])
    tr["engine_speed_rpm"][:] = 1500.0
    tr["drum_speed_rpm"][:] = 1500.0
    tr["shaft1_speed_rpm"] = piecewise(t, [(0.5, 0.0), (2.8, 1500.0)])
    tr["cl1_torque_nm"][:] = np.where(t >= 0.5 - 1e-9, 100.0, 0.0)
    tr["cl1_locked"][t >= 2.8 - 1e-9] = 1
    return tr


def test_launch_from_standstill_starts_at_creep():
    rep = sm.compute_report(launch_trace())
    assert len(rep["launches"]) == 1
    la = rep["launches"][0]
    assert la["t_start"] == pytest.approx(0.5)
    assert la["t_end"] == pytest.approx(2.8)
    assert la["duration_s"] == pytest.approx(2.3)
    assert la["completed"] is True and la["stalled"] is False
    expected_kj = 100.0 * 0.5 * 1500.0 * 2.3 * RPM / 1000.0
    assert la["clutch_energy_kj"] == pytest.approx(expected_kj, rel=1e-4)
    assert rep["shifts"] == []


def test_rolling_creep_launch_starts_at_launch_entry():
    la = sm.compute_report(launch_trace(creep_speed_kph=5.0))["launches"][0]
    assert la["t_start"] == pytest.approx(1.5)


def test_rolling_launch_in_2nd_named_a_cycle_late():
    # Rolling off in 2nd: the TCU enters LAUNCH with gear 0 and names 2nd a cycle later,
    # 3rd still engaged on the odd shaft; CL2 locks. (It was taken for CL1: never completed.)
    tr = launch_trace(creep_speed_kph=12.0)
    t = tr["t_s"]
    tr["odd_gear"][:] = 3
    tr["gear"][:] = np.where(t < 1.51 - 1e-9, 0, 2)
    tr["target_gear"][:] = tr["gear"]
    tr["cl1_locked"][:] = 0
    tr["cl2_locked"][t >= 2.6 - 1e-9] = 1
    la = sm.compute_report(tr)["launches"][0]
    assert la["gear"] == 2
    assert la["completed"] is True and la["t_end"] == pytest.approx(2.6)


def test_creep_only_is_not_a_launch():
    tr = launch_trace()
    tr["tcu_phase"][tr["tcu_phase"] == sm.LAUNCH] = sm.CREEP
    assert sm.compute_report(tr)["launches"] == []


def test_launch_stall_and_incomplete():
    tr = launch_trace()
    t = tr["t_s"]
    tr["stalled"][between(t, 3.5, 3.6)] = 1  # within t_end + 1 s
    assert sm.compute_report(tr)["launches"][0]["stalled"] is True
    tr["stalled"][:] = 0
    tr["stalled"][between(t, 3.9, 4.0)] = 1  # after t_end + 1 s
    assert sm.compute_report(tr)["launches"][0]["stalled"] is False
    # without the stalled column: engine below 400 rpm outside NEUTRAL_OPEN
    del tr["stalled"]
    tr["engine_speed_rpm"][between(t, 2.0, 2.1)] = 300.0
    assert sm.compute_report(tr)["launches"][0]["stalled"] is True
    # launch clutch never locks and the TCU drops to neutral at 3.0 s
    tr = launch_trace()
    tr["cl1_locked"][:] = 0
    tr["tcu_phase"][t >= 3.0 - 1e-9] = sm.NEUTRAL_OPEN
    la = sm.compute_report(tr)["launches"][0]
    assert la["completed"] is False and la["t_end"] == pytest.approx(3.0)


def test_launch_peak_jerk():
    tr = launch_trace()
    t = tr["t_s"]
    tr["vehicle_accel_mps2"] = piecewise(t, [(1.5, 0.0), (1.6, 1.5)])  # 15 m/s³ for 0.1 s
    assert sm.compute_report(tr)["launches"][0]["peak_jerk_mps3"] == pytest.approx(15.0)


# --- estimator ------------------------------------------------------------------------------


def test_estimator_error_rms():
    n = 1000
    tr = {"t_s": np.arange(n) * DT}
    true1, est1 = np.zeros(n), np.zeros(n)
    true1[:400], est1[:400] = 100.0, 103.0  # error +3
    est1[400:500] = 6.0  # true 0, estimate above threshold: error +6
    est1[500:600] = 4.0  # both below 5 Nm: excluded
    true2, est2 = np.full(n, -50.0), np.full(n, -54.0)  # error -4 on all samples
    tr.update(
        cl1_torque_nm=true1, cl1_torque_est_nm=est1, cl2_torque_nm=true2, cl2_torque_est_nm=est2
    )
    e = sm.estimator_error(tr)
    assert e["cl1"]["samples"] == 500
    assert e["cl1"]["rms_error_nm"] == pytest.approx(math.sqrt((400 * 9 + 100 * 36) / 500))
    assert e["cl1"]["max_error_nm"] == pytest.approx(6.0)
    assert e["cl2"]["rms_error_nm"] == pytest.approx(4.0)
    assert e["cl2"]["mean_error_nm"] == pytest.approx(-4.0)
    assert e["samples"] == 1500
    assert e["rms_error_nm"] == pytest.approx(math.sqrt((400 * 9 + 100 * 36 + 1000 * 16) / 1500))
    assert e["max_error_nm"] == pytest.approx(6.0)
    mask = np.zeros(n, dtype=bool)
    mask[:400] = True
    em = sm.estimator_error(tr, mask)
    assert em["samples"] == 800 and em["cl1"]["rms_error_nm"] == pytest.approx(3.0)
    assert em["rms_error_nm"] == pytest.approx(math.sqrt((400 * 9 + 400 * 16) / 800))
    assert sm.estimator_error({"t_s": tr["t_s"]})["rms_error_nm"] is None


# --- traces without truth columns (CAN log) -------------------------------------------------

TRUTH = (
    "cl1_locked",
    "cl2_locked",
    "cl1_torque_nm",
    "cl2_torque_nm",
    "cl1_capacity_nm",
    "cl2_capacity_nm",
    "drum_speed_rpm",
    "output_torque_nm",
    "vehicle_accel_mps2",
    "stalled",
)


def test_trace_without_truth_columns():
    tr = upshift_trace()
    t = tr["t_s"]
    accel = np.where(t >= 1.5, 1.0, 0.0)
    tr["vehicle_speed_kph"] = 30.0 + 3.6 * np.concatenate(([0.0], np.cumsum(accel[:-1] * DT)))
    tr["cl1_torque_est_nm"] = tr["cl1_torque_nm"].copy()
    tr["shaft2_speed_rpm"] = tr["engine_speed_rpm"] - 500.0
    tr["cl2_torque_est_nm"] = piecewise(t, [(1.0, 0.0), (1.9, 200.0)])
    for k in TRUTH:
        del tr[k]
    rep = sm.compute_report(tr)
    sh = rep["shifts"][0]
    assert rep["sources"]["t_end"] == "tcu_phase"
    assert rep["sources"]["clutch_torque"] == {
        "cl1": "cl1_torque_est_nm",
        "cl2": "cl2_torque_est_nm",
    }
    assert rep["sources"]["clutch_input_speed"] == "engine_speed_rpm"
    assert sh["t_end"] == pytest.approx(2.0)  # leaves LOCKUP at 2.0 s
    assert sh["completed"] is True
    assert sh["torque_hole_pct"] is None
    assert sh["peak_jerk_mps3"] == pytest.approx(20.0, rel=1e-3)  # from d/dt speed
    # energy from the estimates: CL2 ramp to 200 Nm at 1.9 s, held to 2.0 s, 500 rpm slip
    e2 = 500.0 * RPM * (0.5 * 200.0 * 0.9 + 200.0 * 0.1)
    assert sh["clutch_energy_kj"] == pytest.approx(e2 / 1000.0, rel=1e-6)
    assert rep["estimator"]["samples"] == 0
    json.dumps(rep)

    tr["tcu_phase"][t >= 2.0 - 1e-9] = sm.SAFE_OPEN  # aborted into the fault reaction
    assert sm.compute_report(tr)["shifts"][0]["completed"] is False


def test_minimal_trace_gives_none_metrics():
    tr = upshift_trace()
    minimal = {k: tr[k] for k in ("t_s", "tcu_phase", "shift_from", "shift_to")}
    rep = sm.compute_report(minimal)
    sh = rep["shifts"][0]
    assert sh["t_end"] == pytest.approx(2.0)
    for key in ("peak_jerk_mps3", "engine_flare_rpm", "torque_hole_pct", "clutch_energy_kj"):
        assert sh[key] is None
    assert rep["summary"]["max_shift_peak_jerk_mps3"] is None
    assert sm.compute_report({"t_s": tr["t_s"]})["shifts"] == []


def test_column_length_mismatch_raises():
    tr = upshift_trace()
    tr["engine_speed_rpm"] = tr["engine_speed_rpm"][:-1]
    with pytest.raises(ValueError):
        sm.compute_report(tr)


# --- plots smoke test -----------------------------------------------------------------------


def test_write_plots_creates_png_files(tmp_path):
    lt = launch_trace()
    ut = upshift_trace()
    tr = {k: np.concatenate((lt[k], ut[k][1:] + (5.0 if k == "t_s" else 0.0))) for k in lt}
    tr["pedal_pct"] = np.full_like(tr["t_s"], 30.0)
    tr["cl1_temp_c"] = np.linspace(60.0, 90.0, len(tr["t_s"]))
    rep = sm.compute_report(tr)
    assert len(rep["launches"]) == 1 and len(rep["shifts"]) == 1
    paths = write_plots(tr, rep, tmp_path / "plots")
    names = sorted(p.name for p in paths)
    assert names == ["launch_01_t0.5s.png", "overview.png", "shift_01_1-2_t6.0s.png"]
    for p in paths:
        assert p.exists() and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    capped = write_plots(tr, None, tmp_path / "capped", max_shift_plots=0)
    assert sorted(p.name for p in capped) == ["launch_01_t0.5s.png", "overview.png"]
