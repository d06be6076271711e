"""Clutch torque from powertrain dynamics, without a friction coefficient (seed §8.5.3).

The half-shaft torque follows from the vehicle side — accelerometer (or differentiated
wheel speed) and road load — and is carried back through the output, the engaged gears and
the input shafts to the clutches (Eq. 8.39 for one clutch, Eq. 8.40 for both). Where both
clutches slip, their torques stand in the ratio of the roller-dependent factors K1/K2
(Eq. 8.41) because μ cancels, which closes the system (Eq. 8.42). Where one clutch is locked
and the other slips (an upshift's torque phase), the ratio condition does not hold: the
slipping clutch is then taken at its learned capacity μ̂·K and the locked one carries the rest.

While the driver brakes, the vehicle-side balance is useless (the brake torque is unknown to
the TCU): the sum of the clutch torques then comes from the engine side instead, the engine
torque reported by the engine ECU less the engine and drum inertia torque, and is split over
the clutches by the same case logic. The gearbox model has no mesh loss (the plant has none),
so the efficiency applied to the vehicle-side balance is a calibration (default 1.0).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from itertools import repeat
from operator import mul, sub

from tcu.slope_kernel import COMPILED as SLOPE_COMPILED
from tcu.slope_kernel import MAX_SIGNALS as SLOPE_MAX_SIGNALS
from tcu.slope_kernel import MAX_WINDOW as SLOPE_MAX_WINDOW
from tcu.slope_kernel import SlopeKernel
from tcu.vehicle_model import RAD_S_PER_RPM, VehicleModel

SLIP_RPM = 30.0  # a clutch with more slip than this is taken as slipping


@dataclass(slots=True)
class ClutchEstimate:
    cl1_nm: float = 0.0
    cl2_nm: float = 0.0
    case: str = "none"  # "single", "both_slipping", "locked_plus_slipping", "open"


class SlopeFilter:
    """Least-squares slope over a sliding window of samples (numerical differentiation).

    The sums run in C (``sum`` over ``map``) and perform the same float operations in the
    same order as the textbook generator form, so the result is bit-identical to it; any
    time stamps (uniform or not) are handled the same way.
    """

    __slots__ = ("_t", "_y", "n")

    def __init__(self, n: int):
        self.n = max(n, 2)
        self._t: deque[float] = deque(maxlen=self.n)
        self._y: deque[float] = deque(maxlen=self.n)

    def update(self, t: float, y: float) -> float:
        self._t.append(t)
        self._y.append(y)
        k = len(self._t)
        if k < 2:
            return 0.0
        mt = sum(self._t) / k
        my = sum(self._y) / k
        dt = list(map(sub, self._t, repeat(mt)))
        num = sum(map(mul, dt, map(sub, self._y, repeat(my))))
        den = sum(map(pow, dt, repeat(2)))
        return num / den if den > 0 else 0.0


class SlopeBank:
    """Several :class:`SlopeFilter` s updated at the same time stamps: the time deviations
    and their sum of squares are computed once per update for all of them (same results).

    Once the window is full, a straight-line update generated for the window length runs:
    the sums unrolled left to right from ``0.0`` exactly as ``sum()`` adds floats (CPython
    3.11), so it is bit-identical to the ``sum(map(...))`` form used while filling.
    """

    __slots__ = ("_t", "_ys", "n", "_full", "_kernel")

    def __init__(self, n: int, count: int):
        self.n = max(n, 2)
        self._t: deque[float] = deque(maxlen=self.n)
        self._ys = tuple(deque(maxlen=self.n) for _ in range(count))
        self._full = _compile_full_window(self.n, count)
        # Compiled, the same sums in C (tcu/slope_kernel.py); else the deques below.
        fits = self.n <= SLOPE_MAX_WINDOW and 1 <= count <= SLOPE_MAX_SIGNALS
        self._kernel = SlopeKernel(self.n, count) if SLOPE_COMPILED and fits else None

    def update(self, t: float, values) -> list[float]:
        if self._kernel is not None:
            return self._kernel.update(t, values)
        self._t.append(t)
        for q, y in zip(self._ys, values, strict=True):
            q.append(y)
        k = len(self._t)
        if k == self.n:
            return self._full(self._t, self._ys)
        if k < 2:
            return [0.0] * len(self._ys)
        mt = sum(self._t) / k
        dt = list(map(sub, self._t, repeat(mt)))
        den = sum(map(pow, dt, repeat(2)))
        if not den > 0:
            return [0.0] * len(self._ys)
        return [sum(map(mul, dt, map(sub, q, repeat(sum(q) / k)))) / den for q in self._ys]


def _compile_full_window(n: int, count: int):
    """``SlopeBank.update`` for a full window of n samples and ``count`` signals, unrolled."""
    ts = [f"t{i}" for i in range(n)]
    ds = [f"d{i}" for i in range(n)]
    src = [
        "def full(tq, qs):",
        f"    {', '.join(ts)}, = tq",
        f"    mt = (0.0 + {' + '.join(ts)}) / {n}",
    ]
    src += [f"    d{i} = t{i} - mt" for i in range(n)]
    src += [
        f"    den = 0.0 + {' + '.join(f'{d} ** 2' for d in ds)}",
        "    if not den > 0:",
        f"        return [0.0] * {count}",
        "    out = []",
        "    for q in qs:",
        f"        {', '.join(f'y{i}' for i in range(n))}, = q",
        f"        my = (0.0 + {' + '.join(f'y{i}' for i in range(n))}) / {n}",
        "        out.append(",
        f"            (0.0 + {' + '.join(f'd{i} * (y{i} - my)' for i in range(n))}) / den",
        "        )",
        "    return out",
    ]
    ns: dict = {}
    exec(compile("\n".join(src) + "\n", f"<slope window {n}>", "exec"), ns)
    return ns["full"]


class ClutchTorqueEstimator:
    def __init__(
        self,
        model: VehicleModel,
        cycle_s: float,
        window_s: float,
        use_accelerometer: bool,
        mesh_efficiency: float = 1.0,
        shaft_drag_nm: float = 0.0,
        shaft_viscous_nms_per_rad: float = 0.0,
    ):
        self.shaft_drag_nm = shaft_drag_nm
        self.shaft_visc = shaft_viscous_nms_per_rad
        self.m = model
        n = max(int(round(window_s / cycle_s)) + 1, 2)
        self.efficiency = mesh_efficiency
        self.engine_inertia = model.engine_inertia + model.drum_inertia
        # Slopes of engine speed, vehicle speed, output speed and both shaft speeds, all
        # sampled at the same instants: one bank of five least-squares slope filters.
        self.slopes = SlopeBank(n, 5)
        # The engine torque over the same window: a slope is the derivative at the window's
        # middle, and the torque it is balanced against must be taken there too (else a
        # spark step reads as a clutch-torque step of its size for half a window).
        self._engine_torque = deque(maxlen=n)
        self.use_accelerometer = use_accelerometer
        self.grade_force_n = 0.0
        self.output_torque_nm = 0.0  # estimated torque into the output from the gears
        self.shaft_acc_rad_s2 = (0.0, 0.0)  # input-shaft accelerations (slope filters)
        self.engine_acc_rad_s2 = 0.0
        self.vehicle_accel_mps2 = 0.0  # differentiated wheel speed

    def update(
        self,
        t: float,
        vehicle_speed_kph: float,
        accel_mps2: float,
        output_rpm: float,
        shaft_rpm: tuple[float, float],
        gears: tuple[int, int],
        k_nominal: tuple[float, float],
        mu_hat: tuple[float, float],
        slip_rpm: tuple[float, float],
        engine_torque_nm: float = 0.0,
        engine_rpm: float = 0.0,
        braking: bool = False,
    ) -> ClutchEstimate:
        m = self.m
        # Engine-side balance: Σ T_cl = T_e − (I_e + I_drum)·ω̇_e (drum taken with the engine).
        w_e_dot, dvdt, w_out_dot, acc1, acc2 = self.slopes.update(
            t,
            (
                engine_rpm * RAD_S_PER_RPM,
                vehicle_speed_kph / 3.6,
                output_rpm * RAD_S_PER_RPM,
                shaft_rpm[0] * RAD_S_PER_RPM,
                shaft_rpm[1] * RAD_S_PER_RPM,
            ),
        )
        te_window = self._engine_torque
        te_window.append(engine_torque_nm)
        te_mid = sum(te_window) / len(te_window)
        engine_side = te_mid - self.engine_inertia * w_e_dot
        v = vehicle_speed_kph / 3.6
        self.vehicle_accel_mps2 = dvdt
        if self.use_accelerometer:
            # The accelerometer measures dv/dt + g·sin(grade): the grade cancels out.
            inertial_n = m.mass_kg * accel_mps2
        else:
            # Seed §8.5.3: wheel speed differentiated; grade from the accelerometer, slowly.
            self.grade_force_n += 0.02 * (m.mass_kg * (accel_mps2 - dvdt) - self.grade_force_n)
            inertial_n = m.mass_kg * dvdt + self.grade_force_n
        wheel_alpha = dvdt / m.tyre_radius_m
        halfshaft = (
            inertial_n + m.road_force_n(v)
        ) * m.tyre_radius_m + m.wheel_inertia * wheel_alpha
        out_torque = halfshaft + m.output_inertia * w_out_dot  # Eq. 8.39 / 8.40 right-hand side
        self.output_torque_nm = out_torque
        # Each geared shaft: T_cl − I_s·ω̇_s = (share of output torque)/r; shafts in neutral
        # take only their own inertia torque.
        r = (m.overall_ratio(gears[0]), m.overall_ratio(gears[1]))
        shaft_acc = (acc1, acc2)
        self.shaft_acc_rad_s2 = shaft_acc
        self.engine_acc_rad_s2 = w_e_dot
        # Shaft torque balance: T_cl,i = I_s,i·ω̇_s,i + drag_i + (gear torque)/r_i.
        inertia_t = (
            m.shaft_inertia[0] * acc1
            + self.shaft_drag_nm
            + self.shaft_visc * shaft_rpm[0] * RAD_S_PER_RPM,
            m.shaft_inertia[1] * acc2
            + self.shaft_drag_nm
            + self.shaft_visc * shaft_rpm[1] * RAD_S_PER_RPM,
        )
        if r[0] < 0 or r[1] < 0:  # reverse: the hollow shaft turns forward, the car backward
            out_torque = -out_torque if r[1] < 0 else out_torque
            r = (abs(r[0]), abs(r[1]))
        k1, k2 = k_nominal
        slipping = (abs(slip_rpm[0]) > SLIP_RPM, abs(slip_rpm[1]) > SLIP_RPM)
        active = (k1 > 2.0, k2 > 2.0)
        est = ClutchEstimate()
        if not active[0] and not active[1]:
            est.case = "open"
            return est
        eff = self.efficiency
        wheel_side = out_torque / eff if out_torque >= 0 else out_torque * eff
        # Eq. 8.40: Σ r_i·T_cl,i = output torque + Σ r_i·(inertia + drag) over the geared
        # shafts (a geared shaft with its clutch open still loads the output).
        total = wheel_side + r[0] * inertia_t[0] + r[1] * inertia_t[1]
        sgn = (1.0 if slip_rpm[0] > 0 else -1.0, 1.0 if slip_rpm[1] > 0 else -1.0)
        single = None
        if active[0] and (not active[1] or r[1] == 0.0):
            single = 0
        elif active[1] and (not active[0] or r[0] == 0.0):
            single = 1
        if single is not None:
            i = single
            if braking:
                t_i = engine_side
            elif r[i]:
                t_i = total / r[i]  # Eq. 8.39
            else:
                t_i = inertia_t[i]  # shaft in neutral: only its own inertia and drag
            if i == 0:
                est.cl1_nm = t_i
            else:
                est.cl2_nm = t_i
            est.case = "single"
        elif braking:
            # Both clutches engaged while braking: engine-side sum, split by the case logic.
            if slipping[0] and slipping[1]:
                denom = sgn[0] * k1 + sgn[1] * k2
                if abs(denom) > 1e-6:
                    mu = engine_side / denom
                    est.cl1_nm = sgn[0] * mu * k1
                    est.cl2_nm = sgn[1] * mu * k2
                est.case = "both_slipping_braking"
            elif slipping[1]:
                est.cl2_nm = sgn[1] * mu_hat[1] * k2
                est.cl1_nm = engine_side - est.cl2_nm
                est.case = "locked_plus_slipping"
            else:
                est.cl1_nm = sgn[0] * mu_hat[0] * k1
                est.cl2_nm = engine_side - est.cl1_nm
                est.case = "locked_plus_slipping"
        elif slipping[0] and slipping[1]:
            # Eq. 8.41: T1/T2 = K1/K2 (signs follow the slips); Eq. 8.42 closes with Eq. 8.40.
            denom = r[0] * sgn[0] * k1 + r[1] * sgn[1] * k2
            if abs(denom) > 1e-6:
                mu = total / denom
                est.cl1_nm = sgn[0] * mu * k1
                est.cl2_nm = sgn[1] * mu * k2
            est.case = "both_slipping"
        else:
            # One locked, one slipping: the slipping clutch at its learned capacity.
            if slipping[1]:
                est.cl2_nm = sgn[1] * mu_hat[1] * k2
                est.cl1_nm = (total - r[1] * est.cl2_nm) / r[0]
            else:
                est.cl1_nm = sgn[0] * mu_hat[0] * k1
                est.cl2_nm = (total - r[0] * est.cl1_nm) / r[1]
            est.case = "locked_plus_slipping"
        return est
