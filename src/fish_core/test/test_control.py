"""fish_core.control.require_finite: the check every controller makes on its solve."""

import numpy as np
import pytest

from fish_core.control import NonFiniteStep, require_finite

NAN, INF = float('nan'), float('inf')


@pytest.mark.parametrize('values, words', [
    ({'cost': 1.0, 'actions': np.ones((3, 2)), 'plan': np.zeros((4, 6))}, None),
    ({'cost': 1e308, 'actions': [-1e308, 0.0]}, None),                    # large but finite: not refused
    ({'cost': NAN}, 'cost nan'),
    ({'cost': -INF}, 'cost -inf'),
    ({'cost': 1.0, 'actions': [[0.5, NAN], [0.5, 0.5]]}, 'actions (1 of 4 values non-finite)'),
    ({'cost': NAN, 'plan': np.full((2, 3), INF)}, 'cost nan, plan (6 of 6 values non-finite)'),
    ({'action': np.array([INF, INF])}, 'action (2 of 2 values non-finite)'),
], ids=['finite', 'huge', 'nan cost', 'inf cost', 'one nan action', 'cost and plan', 'ilc action'])
def test_require_finite_names_what_is_not_finite(values, words):
    if words is None:
        require_finite(**values)
        return
    with pytest.raises(NonFiniteStep) as e:
        require_finite(**values)
    assert str(e.value) == f'non-finite solve: {words}'
