"""The end of a power-on downshift's flare, planned: how much the engine still speeds up in a
catch, and the spark limit that lands it on the target shaft speed.

A catch brakes the flaring engine with two brakes: the spark retard (a limit on the engine
torque that acts after a delay) and the off-going clutch, whose torque rises at a rate up to
that limit, where the engine's acceleration is zero. The engine's angular momentum still to
gain (its inertia times the speed left to the goal) decides when the catch must start and,
once it runs, which limit lands the engine exactly on the goal. Pure functions; the shift
control (``ShiftControl._flare_catch``) supplies the torques, delays and rates.
"""

from __future__ import annotations

LANDING_ITERATIONS = 10  # bisection steps for the landing limit (its range / 1024)


def catch_gain(te: float, limit: float, spark_in: float, a0: float, rate: float, t0: float):
    """Angular momentum (Nms) the engine still gains in a catch until its acceleration is
    zero: its torque ``te`` until the spark limit ``limit`` acts (in ``spark_in`` s), less
    the off-going clutch torque, ``a0`` until ``t0`` and then rising at ``rate`` up to the
    limit (where the engine stops gaining)."""
    if a0 >= limit:
        return max(te - a0, 0.0) * spark_in if te > a0 else 0.0
    t_end = t0 + (limit - a0) / rate  # the clutch at the limit
    t_stop = max(t_end, spark_in)  # ... and the spark acting: the engine stops gaining
    clutch = a0 * t_end + 0.5 * rate * (t_end - t0) ** 2 + limit * (t_stop - t_end)
    engine = te * min(spark_in, t_stop) + limit * max(t_stop - spark_in, 0.0)
    return max(engine - clutch, 0.0)


def landing_limit(
    te: float, lo: float, hi: float, spark_in: float, a0: float, rate: float, left: float
) -> float:
    """The spark limit in [lo, hi] whose catch (clutch from ``a0`` now, rising at ``rate``)
    gains just the ``left`` Nms still to go: ``lo`` when even that gains too much, ``hi``
    when even that gains too little, else found by bisection."""
    if catch_gain(te, lo, spark_in, a0, rate, 0.0) >= left:
        return lo
    if catch_gain(te, hi, spark_in, a0, rate, 0.0) <= left:
        return hi
    for _ in range(LANDING_ITERATIONS):
        mid = 0.5 * (lo + hi)
        if catch_gain(te, mid, spark_in, a0, rate, 0.0) < left:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
