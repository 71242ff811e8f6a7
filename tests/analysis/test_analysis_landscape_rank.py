"""The percentile rank and rank of champion bodies in a landscape distribution."""
import numpy as np
import pytest

from taichi_vox.analysis.landscape import landscape_percentile, landscape_rank


def test_percentile_mid_rank_rule():
    ref = [1.0, 2.0, 2.0, 3.0]
    got = landscape_percentile([0.5, 1.0, 2.0, 2.5, 3.0, 4.0], ref)
    # below + half of equal, over 4 reference bodies
    assert got.tolist() == [0.0, 12.5, 50.0, 75.0, 87.5, 100.0]


def test_percentile_unsorted_reference_and_nan():
    got = landscape_percentile([np.nan, 5.0], [9.0, 1.0, 5.0, 7.0, 3.0])
    assert np.isnan(got[0])
    assert got[1] == pytest.approx(50.0)


@pytest.mark.parametrize("ref", [[], [1.0, np.inf], [np.nan]])
def test_percentile_refuses_bad_reference(ref):
    with pytest.raises(ValueError, match="landscape reference"):
        landscape_percentile([1.0], ref)


def test_rank_matches_table_rank():
    ref = np.array([3.0, 1.0, 2.0, 2.0])
    # landscape_table ranks with method='min': 1 + number strictly greater
    assert landscape_rank(ref, ref).tolist() == [1, 4, 2, 2]
    assert landscape_rank([10.0, 0.0, 2.5], ref).tolist() == [1, 5, 2]
