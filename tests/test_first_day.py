"""What a new user's first day found (issue 23): counts used as asked, one meaning per word, numbers up
to the fall, the optimiser's choice named, small gaps."""

import numpy as np

from ripjax.search.problem import sobol_states


def test_sobol_sets_have_exactly_the_count_asked_for():
    from ripjax.rig import _default_states

    for n in (1, 3, 96, 128):
        assert sobol_states(n).shape == (n, 4) and _default_states(n, seed=1).shape == (n, 4)
    # a power of two is the whole balanced set as before; fewer points are its prefix
    np.testing.assert_array_equal(sobol_states(96, seed=1), sobol_states(128, seed=1)[:96])
