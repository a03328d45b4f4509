import numpy as np
import pytest

from fish_core import dataset
from fish_core.frames import relative_state, world_to_robot
from fish_fdm_sim.collect import collect


def test_collection_is_seeded_and_in_robot_coordinates(tmp_path):
    arrays, meta = collect(40, (0.2, 0.9), seed=5, progress=False)
    again, _ = collect(40, (0.2, 0.9), seed=5, progress=False)
    np.testing.assert_array_equal(arrays['next_state'], again['next_state'])
    assert arrays['state'].shape == (40, 6) and arrays['action'].shape == (40, 2)
    assert np.all((arrays['action'] >= 200) & (arrays['action'] <= 900))
    np.testing.assert_array_equal(arrays['state'][:, :3], 0.0)
    np.testing.assert_allclose(arrays['state'], world_to_robot(arrays['world_state']))
    np.testing.assert_allclose(arrays['next_state'], relative_state(arrays['world_state'],
                                                                    arrays['next_world_state']))
    # chained: within an episode the next state is the following tuple's state
    same = arrays['episode'][1:] == arrays['episode'][:-1]
    np.testing.assert_array_equal(arrays['next_world_state'][:-1][same], arrays['world_state'][1:][same])
    # steps last about b + d (plus the link delay)
    extra = arrays['duration_ms'] - arrays['action'].sum(axis=1)
    assert np.all((extra >= 19.9) & (extra <= 30.1))
    f = tmp_path / 'd.npz'
    dataset.save(str(f), arrays, meta)
    back, back_meta = dataset.load(str(f))
    np.testing.assert_array_equal(back['action'], arrays['action'])
    assert back_meta['count'] == 40 and back_meta['seed'] == 5


def test_bad_range_is_refused():
    with pytest.raises(ValueError):
        collect(5, (0.9, 0.2), progress=False)
    with pytest.raises(ValueError):
        collect(5, (0.2, 5.0), progress=False)
