"""Alignment of streams of different rates onto common times, gaps kept visible."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cableid.errors import RunError
from cableid.io.align import gaps, interpolate


def test_linear_signal_is_reproduced_exactly():
    t_src = np.arange(0, 1.0001, 0.01)
    values = np.c_[3 * t_src + 1, -2 * t_src]
    t_dst = np.arange(0, 1.0, 0.001) + 0.0003
    out, valid = interpolate(t_src, values, t_dst)
    assert valid[:-1].all()
    np.testing.assert_allclose(out[valid], np.c_[3 * t_dst + 1, -2 * t_dst][valid], atol=1e-12)


def test_outside_range_and_gaps_are_invalid_not_bridged():
    t_src = np.r_[np.arange(0, 1, 0.1), np.arange(2.0, 3.0001, 0.1)]  # 1.0 s hole after 0.9
    values = np.sin(t_src)
    t_dst = np.array([-0.05, 0.05, 0.9, 1.5, 1.95, 2.0, 2.55, 3.0, 3.1])
    out, valid = interpolate(t_src, values, t_dst)
    np.testing.assert_array_equal(valid, [False, True, True, False, False, True, True, True,
                                          False])
    assert np.isnan(out[~valid]).all()
    assert out[2] == np.sin(0.9) and out[5] == np.sin(2.0)  # samples on a gap's edge are kept
    _, valid_wide = interpolate(t_src, values, t_dst, max_gap=2.0)
    assert valid_wide[3] and valid_wide[4]


def test_gaps_helper():
    t = np.r_[np.arange(0, 0.1, 0.001), np.arange(0.15, 0.2, 0.001)]
    starts, med = gaps(t)
    assert med == pytest.approx(0.001)
    np.testing.assert_array_equal(starts, [99])


def test_rejects_unsorted_source_and_mismatched_rows():
    with pytest.raises(RunError, match="increasing"):
        interpolate(np.array([0.0, 2.0, 1.0]), np.zeros(3), np.array([0.5]))
    with pytest.raises(RunError, match="3 rows like t_src, got shape \\(2,\\)"):
        interpolate(np.array([0.0, 1.0, 2.0]), np.zeros(2), np.array([0.5]))


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0.001, 1.0), min_size=2, max_size=40), st.integers(0, 2**31))
def test_interpolation_stays_within_neighbours(steps, seed):
    rng = np.random.default_rng(seed)
    t_src = np.cumsum(steps)
    values = rng.normal(size=t_src.size)
    t_dst = rng.uniform(t_src[0] - 1, t_src[-1] + 1, size=30)
    out, valid = interpolate(t_src, values, t_dst, max_gap=np.inf)
    inside = (t_dst >= t_src[0]) & (t_dst <= t_src[-1])
    np.testing.assert_array_equal(valid, inside)
    j = np.clip(np.searchsorted(t_src, t_dst[valid], side="right") - 1, 0, t_src.size - 2)
    lo = np.minimum(values[j], values[j + 1]) - 1e-12
    hi = np.maximum(values[j], values[j + 1]) + 1e-12
    assert np.all((out[valid] >= lo) & (out[valid] <= hi))
