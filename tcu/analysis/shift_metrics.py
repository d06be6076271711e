"""Launch and shift quality metrics from a trace (simulation or replayed CAN log).

A *trace* is a mapping ``column name -> 1-D array`` (dict, ``numpy.lib.npyio.NpzFile``, pandas
``DataFrame``, numpy structured array ...), all columns the same length, sampled uniformly or
not (the metrics use the ``t_s`` column, never an assumed sample rate). Everything here is pure:
no I/O, no plotting, no globals; whole-trace work is vectorised numpy and only per-event slices
are handled in Python, so a 2 M-sample run is analysed in well under a second.

Entry points
------------
``compute_report(trace) -> dict``   launches, shifts, estimator error and a summary.
``estimator_error(trace, mask=None) -> dict``   clutch-torque estimator error.
``jerk_mps3(t, accel, at=None)``    the jerk definition used by the report (reusable by plots).
``vehicle_accel(trace) -> (array | None, source)``   acceleration column or speed derivative.

Conventions and definitions (the exact rules; see also the constants below)
--------------------------------------------------------------------------
Clutches: CL1 drives the odd gears (1, 3, 5) on shaft1; CL2 the even gears and reverse (-1) on
shaft2. A shift's *oncoming* clutch is that of its ``to`` gear, the *off-going* one that of its
``from`` gear (none for gear 0).

Shift detection: a shift starts (``t_start``) at every sample where ``tcu_phase`` is in 4..7 and
either the previous sample was not, or the pair (``shift_from``, ``shift_to``) differs from the
previous sample (so a chained skip shift 6→5→4 gives two shifts). Its *segment* runs until the
phase leaves 4..7 or the next shift starts; ``t_leave`` is the time of the first sample after the
segment (the last sample time if the trace ends inside it).

``t_end`` with lock columns (``cl1_locked`` and ``cl2_locked`` present: the plant's truth in a
simulation trace, synthesized from the speeds and roller positions by
``tcu.replay.log_analysis`` for a CAN log): the first sample at or after ``t_start`` where the
oncoming clutch is locked and ``|off-going clutch torque| < 2 Nm`` (see "Off-going torque"
below), searched up to ``min(t_leave + 1.0 s, next shift's t_start)``. A condition that is
already true at ``t_start`` does not count: it must first be seen false (this only matters for
shifts whose two gears share a clutch, e.g. a 6→4 re-selection; there the torque condition is
dropped and, if ``odd_gear``/``even_gear`` exist, the oncoming shaft must have the ``to`` gear
engaged). No such sample → ``t_end = t_leave`` and ``completed = False``.

``t_end`` without lock columns (e.g. a CAN log without the shaft speeds): ``t_end = t_leave``;
``completed`` is True when the segment went through LOCKUP (7) and the phase after it is LOCKED
(3) or another shift (4..7).

Off-going torque (the 2 Nm condition only): the true ``cl*_torque_nm``, else
``cl*_capacity_est_nm`` (a CAN log: the clutch model's capacity at the measured roller position
with the TCU's learned μ, an upper bound of ``|T|`` that equals it while the clutch slips, as a
released off-going clutch does), else the estimate ``cl*_torque_est_nm``. NaN counts as
released. Which column was used is in ``report["sources"]["offgoing_torque"]``.

Shift type: ``shift_type`` at ``t_start`` if it is 1..4, else the first non-zero code in the
segment; if none, inferred: upshift when ``to > from``, power-on when ``engine_torque_nm`` at
``t_start`` is >= 0 (or when that column is missing).

``torque_phase_s`` / ``inertia_phase_s``: time in phase 5 / 6 between ``t_start`` and ``t_end``,
each sample holding its phase until the next sample (zero-order hold).

Jerk: the derivative of the 50 ms centred moving average of the acceleration, taking the
acceleration as piecewise linear between samples. That derivative is exactly
``(a(t + 25 ms) - a(t - 25 ms)) / 50 ms``, which is what ``jerk_mps3`` evaluates (np.interp),
so non-uniform sampling is handled without resampling. The peak ``|jerk|`` is taken on a 1 ms
grid over ``[t_start, t_end + 0.5 s]`` (clipped to the trace end). Acceleration is
``vehicle_accel_mps2``, or ``np.gradient`` of ``vehicle_speed_kph / 3.6`` if that is missing.

Engine flare: an upshift (type 1, 3) gives the largest ``engine - off-going shaft speed`` over
``[t_start, t_end]`` (0 if never positive); a downshift (2, 4) gives the largest
``engine - oncoming shaft speed`` over ``[t_start, t_end + 0.2 s]`` counted from the first
sample where the engine reaches the oncoming shaft speed (0 if it never reaches it).

Tie-up: ``∫ |T_off| · max(0, ω_off_shaft - ω_in) dt`` over ``[t_start, t_end]`` in kJ, ω in rad/s,
``ω_in = drum_speed_rpm`` (else ``engine_speed_rpm``). It counts only the off-going clutch being
dragged backwards (the upshift tie-up of seed §8.4); an oncoming clutch grabbing before
synchronisation in a downshift is not tie-up by this definition.

Clutch energy: ``∫ (|T_cl1|·|ω_in - ω_shaft1| + |T_cl2|·|ω_in - ω_shaft2|) dt`` over
``[t_start, t_end]`` in kJ. Integrals use the trapezoid rule on the samples in the window; a
NaN sample interval contributes nothing.

Torque hole: ``M`` = time-weighted mean of ``output_torque_nm`` over ``[t_end + 0.2, t_end + 0.5]``
(clipped to the trace end; None if that window is empty); with ``s = sign(M)``:
``hole = max(0, s·M - min over [t_start, t_end] of s·T_out) / |M| · 100``, i.e. for a power-off
shift (M < 0) the hole is the loss of *braking* torque magnitude (a torque that crosses zero
gives > 100 %). ``hole = 0`` when ``|M| <= 10 Nm``.

Clutch torque source: ``cl*_torque_nm`` (truth); a trace without it (CAN log) falls back to the
TCU's ``cl*_torque_est_nm`` for tie-up and energy (t_end: see "Off-going torque"). Which source
was used is in ``report["sources"]``.

Launch: every maximal run of phases CREEP (1) / LAUNCH (2) that contains LAUNCH is one launch.
It starts at the run's first sample if the run begins in CREEP with the vehicle stationary
(``|vehicle_speed_kph| <= 1.0``; unknown speed counts as not stationary), otherwise at the first
LAUNCH sample. A run that is only CREEP (creeping until the clutch locks without the TCU entering
LAUNCH) is not a launch. The launch clutch is that of the first non-zero ``target_gear`` (else
``gear``) in the run from its first LAUNCH sample (the TCU may name it a cycle later), else of the
engaged ``odd_gear``/``even_gear`` there, CL1 by default. ``t_end``: the
first sample where the launch clutch is locked (same "must be seen unlocked first" rule), searched
up to ``min(run end + 1.0 s, next launch start)``, where "run end" is the first sample after the
CREEP/LAUNCH run; if it never locks, ``t_end`` = run end and ``completed = False``. Without lock
columns, ``t_end`` = run end and ``completed`` = the phase there is 3..7 (LOCKED or a shift).
``stalled``: ``stalled == 1`` anywhere in ``[t_start, t_end + 1 s]``; without that
column, engine speed < 400 rpm in that window at a sample whose phase is not NEUTRAL_OPEN; None
if neither can be evaluated.

Estimator: per clutch, samples with ``|true| > 5 Nm or |estimate| > 5 Nm`` (and ``mask``);
``error = estimate - true``; ``rms_error_nm`` (per sample, not time-weighted), ``max_error_nm``
(largest absolute error), ``mean_error_nm`` (bias), ``samples``. Top-level figures pool both
clutches' samples.

Columns each metric needs (missing → the metric is None, nothing raises)
-----------------------------------------------------------------------
=====================  ==========================================================================
everything             ``t_s``; launches and shifts need ``tcu_phase``
shift from/to          ``shift_from``/``shift_to`` (fallback ``gear``/``target_gear`` at t_start)
t_end by lock          ``cl1_locked``, ``cl2_locked`` (truth; a log: 1 where the shaft holds engine
                       speed, see ``log_analysis.synthesize_clutch_states``) + off-going torque
                       for the 2 Nm condition: ``cl*_torque_nm``, else ``cl*_capacity_est_nm``
                       (a log: μ_nominal · MuCorrection · K(roller)), else ``cl*_torque_est_nm``
peak_jerk_mps3         ``vehicle_accel_mps2`` or ``vehicle_speed_kph``
engine_flare_rpm       ``engine_speed_rpm`` and the relevant ``shaft*_speed_rpm``
tie_up_kj              off-going clutch torque, its ``shaft*_speed_rpm``, drum or engine speed
clutch_energy_kj       both clutch torques, both shaft speeds, drum or engine speed
torque_hole_pct        ``output_torque_nm``
stalled                ``stalled`` or (``engine_speed_rpm`` and ``tcu_phase``)
estimator              ``cl*_torque_nm`` and ``cl*_torque_est_nm``
=====================  ==========================================================================
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

# --- codes ---------------------------------------------------------------------------------

NEUTRAL_OPEN = 0
CREEP = 1
LAUNCH = 2
LOCKED = 3
SHIFT_PREP = 4
TORQUE_PHASE = 5
INERTIA_PHASE = 6
LOCKUP = 7
COAST_OPEN = 8
SAFE_OPEN = 9

PHASE_NAMES = {
    NEUTRAL_OPEN: "neutral_open",
    CREEP: "creep",
    LAUNCH: "launch",
    LOCKED: "locked",
    SHIFT_PREP: "shift_prep",
    TORQUE_PHASE: "torque_phase",
    INERTIA_PHASE: "inertia_phase",
    LOCKUP: "lockup",
    COAST_OPEN: "coast_open",
    SAFE_OPEN: "safe_open",
}

SHIFT_TYPE_NAMES = {
    0: "none",
    1: "power_on_upshift",
    2: "power_on_downshift",
    3: "power_off_upshift",
    4: "power_off_downshift",
}
UPSHIFT_TYPES = (1, 3)

# --- definitions' constants ----------------------------------------------------------------

JERK_WINDOW_S = 0.050  # centred moving average before differentiating
JERK_GRID_S = 0.001  # peak |jerk| is searched on this grid
JERK_TAIL_S = 0.5  # peak jerk window: [t_start, t_end + JERK_TAIL_S]
DOWNSHIFT_FLARE_TAIL_S = 0.2  # downshift flare window: [t_start, t_end + this]
HOLE_WINDOW_S = (0.2, 0.5)  # torque-hole reference M: mean over t_end + these
HOLE_MIN_TORQUE_NM = 10.0  # |M| at or below this: hole = 0
OFFGOING_RELEASED_NM = 2.0  # off-going clutch counts as released below this |torque|
LOCK_TIMEOUT_S = 1.0  # a lock is searched up to leaving the phases + this
ESTIMATOR_THRESHOLD_NM = 5.0
STATIONARY_KPH = 1.0
STALL_RPM = 400.0
STALL_TAIL_S = 1.0

RPM_TO_RAD_S = 2.0 * math.pi / 60.0
_EPS_T = 1e-9


# --- column access -------------------------------------------------------------------------


def _raw_column(trace: Any, name: str) -> np.ndarray | None:
    try:
        value = trace[name]
    except (KeyError, ValueError, IndexError, TypeError):
        return None
    if value is None:
        return None
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"trace column {name!r} is not 1-D")
    return arr


class _Trace:
    """Lazy, validated access to a trace's columns."""

    def __init__(self, trace: Any):
        t = _raw_column(trace, "t_s")
        if t is None:
            raise ValueError("trace has no 't_s' column")
        self.src = trace
        self.t = t
        self.n = len(t)
        self._cache: dict[str, np.ndarray | None] = {}
        self._int_cache: dict[tuple[str, int], np.ndarray | None] = {}

    def get(self, name: str) -> np.ndarray | None:
        if name not in self._cache:
            arr = _raw_column(self.src, name)
            if arr is not None and arr.shape != (self.n,):
                raise ValueError(f"trace column {name!r} has length {len(arr)}, t_s has {self.n}")
            self._cache[name] = arr
        return self._cache[name]

    def get_int(self, name: str, fill: int = 0) -> np.ndarray | None:
        """Integer-coded column (rounded; NaN -> `fill`), cached."""
        key = (name, fill)
        if key not in self._int_cache:
            arr = self.get(name)
            if arr is not None:
                arr = np.where(np.isfinite(arr), np.rint(arr), fill).astype(np.int64)
            self._int_cache[key] = arr
        return self._int_cache[key]

    def first(self, *names: str) -> tuple[np.ndarray | None, str | None]:
        for name in names:
            arr = self.get(name)
            if arr is not None:
                return arr, name
        return None, None


def _as_trace(trace: Any) -> _Trace:
    return trace if isinstance(trace, _Trace) else _Trace(trace)


# --- small numeric helpers -----------------------------------------------------------------


def _f(x: Any) -> float | None:
    """JSON-friendly float: None for missing or non-finite values."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _index_range(t: np.ndarray, a: float, b: float) -> tuple[int, int]:
    """Half-open index range of the samples with a <= t <= b."""
    i0 = int(np.searchsorted(t, a - _EPS_T, side="left"))
    i1 = int(np.searchsorted(t, b + _EPS_T, side="right"))
    return i0, max(i0, i1)


def _integrate(t: np.ndarray, y: np.ndarray) -> float:
    """Trapezoid rule; NaN intervals contribute nothing."""
    if len(t) < 2:
        return 0.0
    return float(np.nansum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def _window_mean(t: np.ndarray, y: np.ndarray, a: float, b: float) -> float | None:
    """Time-weighted mean of the piecewise-linear y over [a, b] (clipped to the trace)."""
    a = max(a, float(t[0]))
    b = min(b, float(t[-1]))
    if b < a:
        return None
    i0, i1 = _index_range(t, a, b)
    lo = max(i0 - 1, 0)
    hi = min(i1 + 1, len(t))
    ts, ys = t[lo:hi], y[lo:hi]
    ok = np.isfinite(ys)
    if ok.sum() == 0:
        return None
    ts, ys = ts[ok], ys[ok]
    if b - a <= _EPS_T:
        return float(np.interp(a, ts, ys))
    inner = (ts > a) & (ts < b)
    tt = np.concatenate(([a], ts[inner], [b]))
    yy = np.interp(tt, ts, ys)
    return _integrate(tt, yy) / (b - a)


def _zoh_time(t: np.ndarray, phase: np.ndarray, i0: int, i1: int, code: int) -> float:
    """Time spent in `code` over samples [i0, i1), each holding until the next sample."""
    if i1 <= i0:
        return 0.0
    i1 = min(i1, len(t) - 1)  # the last sample holds for no time
    dt = t[i0 + 1 : i1 + 1] - t[i0:i1]
    return float(np.sum(dt[phase[i0:i1] == code]))


def _first_after_false(cond: np.ndarray) -> int | None:
    """Index of the first True that follows at least one False (a True at index 0 is only
    accepted after the condition has been False once)."""
    falses = np.flatnonzero(~cond)
    if len(falses) == 0:
        return None
    rest = np.flatnonzero(cond[falses[0] :])
    return int(falses[0] + rest[0]) if len(rest) else None


def clutch_of_gear(gear: int) -> int | None:
    """1 for odd gears (CL1, shaft1), 2 for even gears and reverse (CL2, shaft2), None for 0."""
    if gear == 0:
        return None
    return 1 if gear > 0 and gear % 2 == 1 else 2


# --- jerk ----------------------------------------------------------------------------------


def jerk_mps3(
    t: np.ndarray,
    accel: np.ndarray,
    at: np.ndarray | None = None,
    window_s: float = JERK_WINDOW_S,
) -> np.ndarray:
    """Jerk = d/dt of the centred moving average (width `window_s`) of the piecewise-linear
    acceleration, evaluated at times `at` (default: the sample times). Exactly
    (a(t + w/2) - a(t - w/2)) / w. Non-finite acceleration samples are ignored; outside the
    trace the acceleration is held at its end values."""
    t = np.asarray(t, dtype=float)
    accel = np.asarray(accel, dtype=float)
    at = t if at is None else np.asarray(at, dtype=float)
    ok = np.isfinite(accel) & np.isfinite(t)
    if not ok.all():
        t, accel = t[ok], accel[ok]
    if len(t) == 0:
        return np.full(np.shape(at), np.nan)
    h = 0.5 * window_s
    return (np.interp(at + h, t, accel) - np.interp(at - h, t, accel)) / window_s


def vehicle_accel(trace: Any) -> tuple[np.ndarray | None, str | None]:
    """Vehicle acceleration [m/s²]: the ``vehicle_accel_mps2`` column, else the time derivative
    (np.gradient, non-uniform aware) of ``vehicle_speed_kph``. Returns (array, source)."""
    tr = _as_trace(trace)
    acc = tr.get("vehicle_accel_mps2")
    if acc is not None:
        return acc, "vehicle_accel_mps2"
    v = tr.get("vehicle_speed_kph")
    if v is not None and tr.n >= 2:
        return np.gradient(v / 3.6, tr.t), "d/dt vehicle_speed_kph"
    return None, None


# --- derived signals -----------------------------------------------------------------------


class _Signals:
    """The columns the metrics use, with fallbacks resolved once."""

    def __init__(self, tr: _Trace):
        self.tr = tr
        self.t = tr.t
        self.n = tr.n
        self.phase = tr.get_int("tcu_phase", fill=-1)
        self.accel, accel_src = vehicle_accel(tr)
        self.engine_rpm = tr.get("engine_speed_rpm")
        w_in, w_in_src = tr.first("drum_speed_rpm", "engine_speed_rpm")
        self.w_in = None if w_in is None else w_in * RPM_TO_RAD_S
        self.shaft_rpm = {1: tr.get("shaft1_speed_rpm"), 2: tr.get("shaft2_speed_rpm")}
        self.shaft_w = {
            k: (None if v is None else v * RPM_TO_RAD_S) for k, v in self.shaft_rpm.items()
        }
        self.torque: dict[int, np.ndarray | None] = {}
        torque_src: dict[str, str | None] = {}
        for k in (1, 2):
            arr, src = tr.first(f"cl{k}_torque_nm", f"cl{k}_torque_est_nm")
            self.torque[k] = arr
            torque_src[f"cl{k}"] = src
        # The off-going torque of the t_end rule: truth, else the modelled capacity (a log:
        # a bound on |T| that equals it while the clutch slips), else the estimate.
        self.release_torque: dict[int, np.ndarray | None] = {}
        release_src: dict[str, str | None] = {}
        for k in (1, 2):
            arr, src = tr.first(
                f"cl{k}_torque_nm", f"cl{k}_capacity_est_nm", f"cl{k}_torque_est_nm"
            )
            self.release_torque[k] = arr
            release_src[f"cl{k}"] = src
        l1, l2 = tr.get("cl1_locked"), tr.get("cl2_locked")
        self.locked = None if l1 is None or l2 is None else {1: l1 > 0.5, 2: l2 > 0.5}
        self.out_torque = tr.get("output_torque_nm")
        self.engine_torque = tr.get("engine_torque_nm")
        self.speed_kph = tr.get("vehicle_speed_kph")
        self.odd_gear = tr.get_int("odd_gear")
        self.even_gear = tr.get_int("even_gear")
        self.stalled = tr.get("stalled")
        self.sources = {
            "t_end": "clutch_lock" if self.locked is not None else "tcu_phase",
            "accel": accel_src,
            "clutch_input_speed": w_in_src,
            "clutch_torque": torque_src,
            "offgoing_torque": release_src,
        }

    def engaged(self, clutch: int) -> np.ndarray | None:
        return self.odd_gear if clutch == 1 else self.even_gear


# --- per-event metrics ---------------------------------------------------------------------


def _peak_jerk(sig: _Signals, a: float, b: float) -> float | None:
    if sig.accel is None or sig.n == 0:
        return None
    t = sig.t
    b = max(min(b, float(t[-1])), a)
    h = 0.5 * JERK_WINDOW_S
    lo = max(int(np.searchsorted(t, a - h, side="right")) - 1, 0)
    hi = min(int(np.searchsorted(t, b + h, side="left")) + 1, sig.n)
    steps = int(math.floor((b - a) / JERK_GRID_S + 1e-9))
    grid = a + np.arange(steps + 1) * JERK_GRID_S
    if grid[-1] < b - _EPS_T:
        grid = np.append(grid, b)
    jerk = np.abs(jerk_mps3(t[lo:hi], sig.accel[lo:hi], grid))
    return _f(np.nanmax(jerk)) if np.isfinite(jerk).any() else None


def _clutch_energy_kj(sig: _Signals, i0: int, i1: int) -> float | None:
    """i0..i1 inclusive."""
    if sig.w_in is None:
        return None
    parts = []
    for k in (1, 2):
        tq, w = sig.torque[k], sig.shaft_w[k]
        if tq is None or w is None:
            return None
        parts.append(np.abs(tq[i0 : i1 + 1]) * np.abs(sig.w_in[i0 : i1 + 1] - w[i0 : i1 + 1]))
    return _integrate(sig.t[i0 : i1 + 1], parts[0] + parts[1]) / 1000.0


def _tie_up_kj(sig: _Signals, i0: int, i1: int, off: int | None) -> float | None:
    if off is None:
        return 0.0
    tq, w = sig.torque[off], sig.shaft_w[off]
    if tq is None or w is None or sig.w_in is None:
        return None
    s = slice(i0, i1 + 1)
    power = np.abs(tq[s]) * np.maximum(0.0, w[s] - sig.w_in[s])
    return _integrate(sig.t[s], power) / 1000.0


def _flare_rpm(
    sig: _Signals, i0: int, i1: int, upshift: bool, off: int | None, on: int | None
) -> float | None:
    eng = sig.engine_rpm
    if eng is None:
        return None
    if upshift:
        if off is None or sig.shaft_rpm[off] is None:
            return None
        d = eng[i0 : i1 + 1] - sig.shaft_rpm[off][i0 : i1 + 1]
        return max(0.0, float(np.nanmax(d))) if np.isfinite(d).any() else None
    if on is None or sig.shaft_rpm[on] is None:
        return None
    j0, j1 = _index_range(sig.t, sig.t[i0], sig.t[i1] + DOWNSHIFT_FLARE_TAIL_S)
    d = eng[j0:j1] - sig.shaft_rpm[on][j0:j1]
    reached = np.flatnonzero(d >= 0.0)
    if len(reached) == 0:
        return 0.0
    return max(0.0, float(np.nanmax(d[reached[0] :])))


def _torque_hole_pct(sig: _Signals, i0: int, i1: int) -> float | None:
    tq = sig.out_torque
    if tq is None:
        return None
    t_end = float(sig.t[i1])
    m = _window_mean(sig.t, tq, t_end + HOLE_WINDOW_S[0], t_end + HOLE_WINDOW_S[1])
    if m is None:
        return None
    if abs(m) <= HOLE_MIN_TORQUE_NM:
        return 0.0
    s = 1.0 if m > 0 else -1.0
    seg = s * tq[i0 : i1 + 1]
    if not np.isfinite(seg).any():
        return None
    return max(0.0, s * m - float(np.nanmin(seg))) / abs(m) * 100.0


# --- shifts --------------------------------------------------------------------------------


def _shift_type(sig: _Signals, type_col: np.ndarray | None, s: int, e: int, frm: int, to: int):
    if type_col is not None:
        code = int(type_col[s])
        if code not in SHIFT_TYPE_NAMES or code == 0:
            nz = type_col[s:e][(type_col[s:e] >= 1) & (type_col[s:e] <= 4)]
            code = int(nz[0]) if len(nz) else 0
        if code in (1, 2, 3, 4):
            return code
    up = to > frm
    power_on = True
    if sig.engine_torque is not None and np.isfinite(sig.engine_torque[s]):
        power_on = sig.engine_torque[s] >= 0.0
    if power_on:
        return 1 if up else 2
    return 3 if up else 4


def _lock_end(
    sig: _Signals, s: int, search_end_t: float, on: int | None, off: int | None, to: int
) -> int | None:
    """Index of the lock that ends an event, or None."""
    if sig.locked is None or on is None:
        return None
    _, j1 = _index_range(sig.t, sig.t[s], search_end_t)
    j1 = max(j1, s + 1)
    cond = sig.locked[on][s:j1].copy()
    if off is not None and off != on:
        tq = sig.release_torque[off]
        if tq is not None:
            cond &= ~(np.abs(tq[s:j1]) >= OFFGOING_RELEASED_NM)  # NaN counts as released
    elif off == on:
        eng = sig.engaged(on)
        if eng is not None:
            cond &= eng[s:j1] == to
    k = _first_after_false(cond)
    return None if k is None else s + k


def _detect_shifts(sig: _Signals) -> list[dict]:
    phase, t, n = sig.phase, sig.t, sig.n
    if phase is None or n == 0:
        return []
    tr = sig.tr
    frm_col = tr.get_int("shift_from")
    to_col = tr.get_int("shift_to")
    gear_col = tr.get_int("gear")
    target_col = tr.get_int("target_gear")
    type_col = tr.get_int("shift_type")

    in_shift = (phase >= SHIFT_PREP) & (phase <= LOCKUP)
    prev_in = np.concatenate(([False], in_shift[:-1]))
    starts_mask = in_shift & ~prev_in
    if frm_col is not None and to_col is not None:
        key = frm_col * 64 + to_col
        starts_mask |= in_shift & np.concatenate(([True], key[1:] != key[:-1]))
    starts = np.flatnonzero(starts_mask)
    exits = np.flatnonzero(prev_in & ~in_shift)  # first sample after each run

    shifts = []
    for k, s in enumerate(starts):
        s = int(s)
        x = np.searchsorted(exits, s, side="right")
        e = int(exits[x]) if x < len(exits) else n
        nxt = int(starts[k + 1]) if k + 1 < len(starts) else n
        e = min(e, nxt)  # segment [s, e)
        i_leave = min(e, n - 1)
        t_leave = float(t[i_leave])

        if frm_col is not None and to_col is not None:
            frm, to = int(frm_col[s]), int(to_col[s])
        else:
            frm = int(gear_col[s]) if gear_col is not None else 0
            to = int(target_col[s]) if target_col is not None else 0
        code = _shift_type(sig, type_col, s, e, frm, to)
        on, off = clutch_of_gear(to), clutch_of_gear(frm)

        search_end = t_leave + LOCK_TIMEOUT_S
        if nxt < n:
            search_end = min(search_end, float(t[nxt]))
        lock = _lock_end(sig, s, search_end, on, off, to)
        if sig.locked is not None and on is not None:
            completed = lock is not None
            i_end = lock if lock is not None else i_leave
        else:
            seg = phase[s:e]
            completed = bool((seg == LOCKUP).any() and e < n and LOCKED <= phase[e] <= LOCKUP)
            i_end = i_leave

        t0, t1 = float(t[s]), float(t[i_end])
        upshift = code in UPSHIFT_TYPES
        shifts.append(
            {
                "from": frm,
                "to": to,
                "type": SHIFT_TYPE_NAMES[code],
                "t_start": t0,
                "t_end": t1,
                "torque_phase_s": _zoh_time(t, phase, s, i_end, TORQUE_PHASE),
                "inertia_phase_s": _zoh_time(t, phase, s, i_end, INERTIA_PHASE),
                "duration_s": t1 - t0,
                "peak_jerk_mps3": _peak_jerk(sig, t0, t1 + JERK_TAIL_S),
                "engine_flare_rpm": _f(_flare_rpm(sig, s, i_end, upshift, off, on)),
                "torque_hole_pct": _f(_torque_hole_pct(sig, s, i_end)),
                "clutch_energy_kj": _f(_clutch_energy_kj(sig, s, i_end)),
                "tie_up_kj": _f(_tie_up_kj(sig, s, i_end, off)),
                "completed": bool(completed),
            }
        )
    return shifts


# --- launches ------------------------------------------------------------------------------


def _launch_clutch(sig: _Signals, i: int, end: int) -> tuple[int, int]:
    tr = sig.tr
    for name in ("target_gear", "gear"):
        col = tr.get_int(name)
        # (the TCU may name its launch gear a cycle after it enters LAUNCH: from standstill
        # the idle shafts' gears decide nothing, rolling they can be any)
        nonzero = np.flatnonzero(col[i:end] != 0) if col is not None else []
        if len(nonzero):
            gear = int(col[i + nonzero[0]])
            return gear, clutch_of_gear(gear)
    if sig.odd_gear is not None and sig.odd_gear[i] != 0:
        return int(sig.odd_gear[i]), 1
    if sig.even_gear is not None and sig.even_gear[i] != 0:
        return int(sig.even_gear[i]), 2
    return 1, 1


def _stalled(sig: _Signals, a: float, b: float) -> bool | None:
    j0, j1 = _index_range(sig.t, a, b)
    if sig.stalled is not None:
        return bool(np.any(sig.stalled[j0:j1] > 0.5))
    if sig.engine_rpm is not None and sig.phase is not None:
        low = sig.engine_rpm[j0:j1] < STALL_RPM
        return bool(np.any(low & (sig.phase[j0:j1] != NEUTRAL_OPEN)))
    return None


def _detect_launches(sig: _Signals) -> list[dict]:
    phase, t, n = sig.phase, sig.t, sig.n
    if phase is None or n == 0:
        return []
    in_run = (phase == CREEP) | (phase == LAUNCH)
    prev = np.concatenate(([False], in_run[:-1]))
    run_starts = np.flatnonzero(in_run & ~prev)
    run_ends = np.flatnonzero(prev & ~in_run)  # first sample after each run

    runs = []
    for rs in run_starts:
        rs = int(rs)
        x = np.searchsorted(run_ends, rs, side="right")
        re = int(run_ends[x]) if x < len(run_ends) else n
        is_launch = np.flatnonzero(phase[rs:re] == LAUNCH)
        if len(is_launch):
            runs.append((rs, re, rs + int(is_launch[0])))

    launches = []
    for k, (rs, re, first_launch) in enumerate(runs):
        stationary = (
            sig.speed_kph is not None
            and np.isfinite(sig.speed_kph[rs])
            and abs(sig.speed_kph[rs]) <= STATIONARY_KPH
        )
        s = rs if (phase[rs] == CREEP and stationary) else first_launch
        gear, clutch = _launch_clutch(sig, first_launch, re)
        i_leave = min(re, n - 1)
        search_end = float(t[i_leave]) + LOCK_TIMEOUT_S
        if k + 1 < len(runs):
            search_end = min(search_end, float(t[runs[k + 1][0]]))
        lock = _lock_end(sig, s, search_end, clutch, None, gear)
        if sig.locked is not None:
            completed = lock is not None
            i_end = lock if lock is not None else i_leave
        else:
            completed = bool(re < n and LOCKED <= phase[re] <= LOCKUP)
            i_end = i_leave
        t0, t1 = float(t[s]), float(t[i_end])
        launches.append(
            {
                "t_start": t0,
                "t_end": t1,
                "duration_s": t1 - t0,
                "gear": gear,
                "clutch_energy_kj": _f(_clutch_energy_kj(sig, s, i_end)),
                "peak_jerk_mps3": _peak_jerk(sig, t0, t1 + JERK_TAIL_S),
                "stalled": _stalled(sig, t0, t1 + STALL_TAIL_S),
                "completed": bool(completed),
            }
        )
    return launches


# --- estimator -----------------------------------------------------------------------------


def _error_stats(err: np.ndarray) -> dict:
    if len(err) == 0:
        return {"rms_error_nm": None, "max_error_nm": None, "mean_error_nm": None, "samples": 0}
    return {
        "rms_error_nm": _f(np.sqrt(np.mean(err * err))),
        "max_error_nm": _f(np.max(np.abs(err))),
        "mean_error_nm": _f(np.mean(err)),
        "samples": int(len(err)),
    }


def estimator_error(trace: Any, mask: np.ndarray | None = None) -> dict:
    """Clutch-torque estimator error (estimate - true) over the samples where either the true
    or the estimated torque exceeds 5 Nm in magnitude (and `mask`, a boolean array of the
    trace's length, is True). Returns {rms_error_nm, max_error_nm, mean_error_nm, samples,
    cl1: {...}, cl2: {...}}; figures are None (samples 0) where the columns are missing."""
    tr = _as_trace(trace)
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (tr.n,):
            raise ValueError("mask must have the trace's length")
    out: dict[str, Any] = {}
    pooled = []
    for k in (1, 2):
        true, est = tr.get(f"cl{k}_torque_nm"), tr.get(f"cl{k}_torque_est_nm")
        if true is None or est is None:
            out[f"cl{k}"] = _error_stats(np.empty(0))
            continue
        sel = (np.abs(true) > ESTIMATOR_THRESHOLD_NM) | (np.abs(est) > ESTIMATOR_THRESHOLD_NM)
        sel &= np.isfinite(true) & np.isfinite(est)
        if mask is not None:
            sel &= mask
        err = est[sel] - true[sel]
        out[f"cl{k}"] = _error_stats(err)
        pooled.append(err)
    top = _error_stats(np.concatenate(pooled) if pooled else np.empty(0))
    return {**top, "cl1": out["cl1"], "cl2": out["cl2"]}


# --- report --------------------------------------------------------------------------------


def _worst(events: list[dict], key: str) -> tuple[float | None, int | None]:
    best, idx = None, None
    for i, ev in enumerate(events):
        v = ev.get(key)
        if v is not None and (best is None or v > best):
            best, idx = v, i
    return best, idx


def _summary(launches: list[dict], shifts: list[dict], estimator: dict) -> dict:
    by_type = {name: 0 for code, name in SHIFT_TYPE_NAMES.items() if code}
    for sh in shifts:
        by_type[sh["type"]] = by_type.get(sh["type"], 0) + 1
    durations = [sh["duration_s"] for sh in shifts if sh["completed"]]
    summary: dict[str, Any] = {
        "n_launches": len(launches),
        "n_launches_completed": sum(1 for la in launches if la["completed"]),
        "n_stalls": sum(1 for la in launches if la["stalled"]),
        "n_shifts": len(shifts),
        "n_shifts_completed": sum(1 for sh in shifts if sh["completed"]),
        "n_shifts_by_type": by_type,
        "mean_shift_duration_s": _f(np.mean(durations)) if durations else None,
        "estimator_rms_error_nm": estimator["rms_error_nm"],
        "worst_shift": {},
        "worst_launch": {},
    }
    for key in (
        "duration_s",
        "peak_jerk_mps3",
        "engine_flare_rpm",
        "torque_hole_pct",
        "tie_up_kj",
        "clutch_energy_kj",
    ):
        value, idx = _worst(shifts, key)
        summary[f"max_shift_{key}"] = value
        summary["worst_shift"][key] = idx
    for key in ("duration_s", "peak_jerk_mps3", "clutch_energy_kj"):
        value, idx = _worst(launches, key)
        summary[f"max_launch_{key}"] = value
        summary["worst_launch"][key] = idx
    return summary


def compute_report(trace: Any) -> dict:
    """Analyse a whole trace. Returns a JSON-serialisable dict:

    ``launches``: list of {t_start, t_end, duration_s, gear, clutch_energy_kj, peak_jerk_mps3,
    stalled, completed}; ``shifts``: list of {from, to, type, t_start, t_end, torque_phase_s,
    inertia_phase_s, duration_s, peak_jerk_mps3, engine_flare_rpm, torque_hole_pct,
    clutch_energy_kj, tie_up_kj, completed}; ``estimator``: estimator_error over the whole
    trace; ``estimator_during_shifts``: the same restricted to the shifts' [t_start, t_end];
    ``summary``: counts and worst values (``worst_shift[metric]`` is an index into ``shifts``);
    ``sources``: which columns the metrics came from. Metrics whose columns are missing are None.
    """
    tr = _as_trace(trace)
    sig = _Signals(tr)
    launches = _detect_launches(sig)
    shifts = _detect_shifts(sig)
    estimator = estimator_error(tr)
    in_shifts = np.zeros(tr.n, dtype=bool)
    for sh in shifts:
        i0, i1 = _index_range(tr.t, sh["t_start"], sh["t_end"])
        in_shifts[i0:i1] = True
    return {
        "n_samples": tr.n,
        "duration_s": float(tr.t[-1] - tr.t[0]) if tr.n else 0.0,
        "launches": launches,
        "shifts": shifts,
        "estimator": estimator,
        "estimator_during_shifts": estimator_error(tr, in_shifts),
        "summary": _summary(launches, shifts, estimator),
        "sources": sig.sources,
    }
