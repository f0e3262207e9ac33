"""The waypoint environment's helpers against direct definitions."""

from __future__ import annotations

import numpy as np
import pytest

from avgen_policy.waypoint_env import pool_max


def test_pool_max_is_the_maximum_of_each_block():
    rng = np.random.default_rng(3)
    x = rng.random((2, 12, 9)).astype(np.float32)
    out = pool_max(x, 3)
    assert out.shape == (2, 4, 3) and out.dtype == np.float32
    for c in range(2):
        for i in range(4):
            for j in range(3):
                assert out[c, i, j] == x[c, 3 * i : 3 * i + 3, 3 * j : 3 * j + 3].max()
    assert pool_max(x, 1) is x


def test_pool_max_rejects_sides_that_are_not_multiples():
    with pytest.raises(ValueError, match="multiples of 3"):
        pool_max(np.zeros((2, 10, 9)), 3)
