"""The flare catch's physics (tcu/flare_catch.py) against a direct time integration."""

import numpy as np
import pytest

from tcu.flare_catch import catch_gain, landing_limit


def integrated_gain(te, limit, spark_in, a0, rate, t0, dt=1e-5):
    """∫ (engine torque - clutch torque) dt until the engine stops gaining: the engine gives
    ``te`` until the spark limit acts at ``spark_in``, then ``limit``; the clutch holds ``a0``
    until ``t0``, then rises at ``rate`` up to ``limit``."""
    t = np.arange(0.0, 5.0, dt)
    engine = np.where(t < spark_in, te, limit)
    clutch = np.minimum(a0 + rate * np.maximum(t - t0, 0.0), max(limit, a0))
    net = engine - clutch
    stop = np.flatnonzero((clutch >= limit) & (t >= spark_in))
    end = stop[0] if len(stop) else len(t)
    return float(np.sum(np.maximum(net[:end], 0.0)) * dt)


@pytest.mark.parametrize(
    "te, limit, spark_in, a0, rate, t0",
    [
        (190.0, 63.0, 0.035, 0.0, 850.0, 0.02),  # the demo kickdown's catch
        (150.0, 100.0, 0.01, 20.0, 400.0, 0.0),  # the spark acts before the clutch is there
        (120.0, 60.0, 0.2, 10.0, 850.0, 0.05),  # the clutch reaches the limit first
        (80.0, 40.0, 0.03, 50.0, 850.0, 0.0),  # the clutch already above the limit
    ],
)
def test_catch_gain_is_the_integral_of_the_net_engine_torque(te, limit, spark_in, a0, rate, t0):
    assert catch_gain(te, limit, spark_in, a0, rate, t0) == pytest.approx(
        integrated_gain(te, limit, spark_in, a0, rate, t0), abs=0.02
    )


def test_landing_limit_lands_on_what_is_left_and_clamps_at_its_range():
    te, spark_in, a0, rate = 190.0, 0.035, 5.0, 850.0
    lo, hi = 63.0, 190.0
    g_lo, g_hi = (
        catch_gain(te, lo, spark_in, a0, rate, 0.0),
        catch_gain(te, hi, spark_in, a0, rate, 0.0),
    )
    assert g_lo < g_hi  # a deeper spark cut gains less
    left = 0.5 * (g_lo + g_hi)
    limit = landing_limit(te, lo, hi, spark_in, a0, rate, left)
    assert lo < limit < hi
    assert catch_gain(te, limit, spark_in, a0, rate, 0.0) == pytest.approx(left, rel=0.01)
    assert landing_limit(te, lo, hi, spark_in, a0, rate, 0.5 * g_lo) == lo  # cannot stop sooner
    assert landing_limit(te, lo, hi, spark_in, a0, rate, 2.0 * g_hi) == hi  # no cut needed
