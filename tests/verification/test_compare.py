"""The comparison records (verification/compare.py): the running comparison of a long loop
equals the one of its stacked blocks, and the ulp distance without object integers."""

from __future__ import annotations

import numpy as np
import pytest

from verification.compare import RunningComparison, compare_arrays, ulp_distance

SEED = 3203


@pytest.mark.parametrize("block", [1, 7, 1000])
def test_running_comparison_is_the_comparison_of_the_stacked_blocks(block):
    rng = np.random.default_rng(SEED)
    ref = rng.normal(size=(2500, 3)) * 10.0 ** rng.integers(-3, 3, size=(1, 3))
    act = ref * (1 + rng.normal(size=ref.shape) * 1e-12)
    act[1234, 1] = np.nextafter(act[1234, 1], np.inf) * 1.000001         # one larger error
    running = RunningComparison("x", "m", rtol=1e-9)
    for a in range(0, len(ref), block):
        running.update(act[a:a + block], ref[a:a + block])
    assert running.result() == compare_arrays("x", "m", act, ref, rtol=1e-9)
    act[2000, 0] = np.nan
    running.update(act[2000:2001], ref[2000:2001])
    assert not running.result().passed


def test_ulp_distance_counts_doubles_across_zero_and_exactly_on_one_side():
    a = np.array([1.0, -1.0, 0.0, 5e-324, 1e300, 2.0])
    b = np.array([np.nextafter(1.0, 2.0), np.nextafter(-1.0, -2.0), -0.0, -5e-324, 1e300, np.nextafter(2.0, 3.0)])
    np.testing.assert_array_equal(ulp_distance(a, b), [1, 1, 0, 2, 0, 1])
    big = ulp_distance(np.array([1.0]), np.array([-1.0]))[0]
    assert big == pytest.approx(2 * np.float64(1.0).view(np.int64), rel=1e-15)
