"""Gain tables (control/tables.py): linear interpolation, clamped, on uniform and non-uniform grids."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hinfwalk.control.tables import grid_table


@settings(max_examples=30, deadline=None)
@given(st.integers(2, 400), st.booleans(), st.integers(0, 2**31 - 1))
def test_grid_table_is_numpy_interp_clamped(n, uniform, seed):
    rng = np.random.default_rng(seed)
    grid = np.linspace(-0.3, 0.4, n) if uniform else np.sort(rng.uniform(-0.3, 0.4, n))
    if not uniform and np.min(np.diff(grid)) <= 1e-9:
        return
    values = rng.normal(size=(n, 2, 3))
    table = grid_table(grid, values, "t")
    # inside, at every grid point (where a closed-form index and a search can disagree by one), and outside
    xs = np.concatenate([rng.uniform(-0.3, 0.4, 50), grid, [-1.0, 2.0]])
    for x in xs:
        got = np.array(table(x))
        xc = min(max(x, grid[0]), grid[-1])
        want = np.array([[np.interp(xc, grid, values[:, i, j]) for j in range(3)] for i in range(2)])
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
