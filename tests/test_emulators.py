"""The emulators' inputs: wrench sources and fault plans are checked and reproducible."""
from __future__ import annotations

import numpy as np
import pytest

from sim_drivers.emulator_faults import FaultPlan
from sim_drivers.jr3_can_node import Jr3CanNode
from sim_drivers.wrench_source import as_wrench_source


def test_sources_read_by_time_or_by_index():
    by_time = as_wrench_source(lambda t: ([t, 0, 0], [0, 0, 2 * t]))
    np.testing.assert_array_equal(by_time(7, 0.5), [0.5, 0, 0, 0, 0, 1.0])
    table = np.arange(18.0).reshape(3, 6)
    by_index = as_wrench_source(table)
    np.testing.assert_array_equal(by_index(4, 123.0), table[1])


@pytest.mark.parametrize("source, message", [
    (np.zeros((5, 3)), r"shape \(N, 6\)"),
    (np.full((2, 6), np.nan), "non-finite"),
])
def test_bad_source_arrays_are_rejected(source, message):
    with pytest.raises(ValueError, match=message):
        as_wrench_source(source)


def test_bad_source_callables_are_named_with_the_time():
    source = as_wrench_source(lambda t: ([1, 2], [3, 4, 5]))
    with pytest.raises(ValueError, match="t=0.25"):
        source(1, 0.25)


def test_sampled_fault_plans_are_reproducible_disjoint_and_spaced():
    a = FaultPlan.sampled(np.random.default_rng(3), 500, drop=5, reorder=4, corrupt=6)
    b = FaultPlan.sampled(np.random.default_rng(3), 500, drop=5, reorder=4, corrupt=6)
    assert a == b
    chosen = sorted(a.drop | a.reorder | a.corrupt)
    assert len(chosen) == 15 and min(chosen) >= 10 and max(chosen) < 500
    assert min(np.diff(chosen)) >= 4
    with pytest.raises(ValueError, match="do not fit"):
        FaultPlan.sampled(np.random.default_rng(0), 50, drop=20)


def test_fault_plans_reject_overlaps_and_negative_indices():
    with pytest.raises(ValueError, match="only one of"):
        FaultPlan(drop={5}, corrupt={5})
    with pytest.raises(ValueError, match="FaultPlan.reorder"):
        FaultPlan(reorder={-1})


def test_node_full_scales_must_fit_the_protocol():
    with pytest.raises(ValueError, match="full_scales"):
        Jr3CanNode(np.zeros((1, 6)), channel="emulator-test", full_scales=(100, 100, 100, 1.25, 1, 1))
    with pytest.raises(ValueError, match="full_scales"):
        Jr3CanNode(np.zeros((1, 6)), channel="emulator-test", full_scales=(70000, 100, 100, 1, 1, 1))
