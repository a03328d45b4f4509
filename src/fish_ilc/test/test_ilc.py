import math

import numpy as np
import pytest
import torch

from fish_core import assets as core_assets
from fish_core import fdm
from fish_core.frames import compose
from fish_core.path import bezier_path, get_ref
from fish_core.units import pose_si_to_paper
from fish_ilc import assets, demonstrations
from fish_ilc.controller import IlcController
from fish_ilc.policy import IlcNet, IlcPolicy, ModelError, features, load
from fish_ilc.train import train_bc

PATH_M = bezier_path()
PATH_MM = pose_si_to_paper(PATH_M)


def test_features_do_not_depend_on_where_the_robot_is():
    rng = np.random.default_rng(0)
    s = np.column_stack([rng.uniform(0, 600, 20), rng.uniform(0, 600, 20), rng.uniform(-3, 3, 20),
                         rng.normal(0, 10, (20, 2)), rng.normal(0, 0.3, 20)])
    ref = np.column_stack([s[:, :2] + rng.normal(0, 30, (20, 2)), rng.uniform(-3, 3, 20)])
    f = features(s, ref)
    # move and turn the whole scene rigidly: the robot-frame inputs stay the same
    move = np.array([123.0, -45.0, 0.7, 0.0, 0.0, 0.0])
    s2 = compose(np.broadcast_to(move, s.shape), np.column_stack([s[:, :3], s[:, 3:]]))
    ref2 = compose(np.broadcast_to(move, s.shape), np.column_stack([ref, np.zeros((20, 3))]))[:, :3]
    np.testing.assert_allclose(features(s2, ref2), f, atol=1e-9)
    # the one-state path of the control step gives the same numbers
    np.testing.assert_allclose([features(a, b) for a, b in zip(s, ref)], f, atol=1e-12)
    # hand-computed: robot at the origin heading +y, reference 10 mm ahead
    one = features(np.array([0.0, 0.0, math.pi / 2, 0.0, 5.0, 0.1]), np.array([0.0, 10.0, math.pi / 2]))
    np.testing.assert_allclose(one, [5.0, 0.0, 0.1, 10.0, 0.0, 0.0], atol=1e-12)


def test_training_reduces_the_imitation_loss():
    data, _, _ = demonstrations.load(assets.shipped(assets.DEMONSTRATIONS))
    idx = np.random.default_rng(1).permutation(len(data['state']))[:300]
    net, report = train_bc(data['features'][idx], data['action'][idx], epochs=60, seed=2, progress=False)
    assert report['train_mse'] < 0.5 * report['initial_train_mse']
    assert report['val_mse'] < report['initial_train_mse']


def test_outputs_stay_in_the_on_time_range_and_numpy_matches_torch():
    torch.manual_seed(0)
    net = IlcNet(250.0, 800.0)
    rng = np.random.default_rng(3)
    extreme = IlcPolicy(net).action_ms(rng.normal(0, 1e4, (500, 6)))
    assert np.all((extreme >= 250.0) & (extreme <= 800.0))
    x = torch.as_tensor(rng.normal(0, 30, (500, 6)), dtype=torch.float32)
    with torch.no_grad():
        torch_ms = net.to_ms(net.forward_unit(x)).numpy()
    np.testing.assert_allclose(IlcPolicy(net).action_ms(x.numpy().astype(np.float64)), torch_ms, rtol=1e-5)


def test_model_file_round_trip_and_errors(tmp_path):
    torch.manual_seed(1)
    net = IlcNet(200.0, 900.0)
    net.save(str(tmp_path / 'i.pt'), {'method': 'BC'})
    _, policy = load(str(tmp_path / 'i.pt'))
    x = np.random.default_rng(4).normal(0, 5, (3, 6))
    np.testing.assert_allclose(policy.action_ms(x), IlcPolicy(net).action_ms(x))
    assert policy.meta == {'method': 'BC'}
    (tmp_path / 'bad.pt').write_text('nope')
    with pytest.raises(ModelError):
        load(str(tmp_path / 'bad.pt'))


def test_demonstrations_record_state_reference_and_action(tmp_path):
    settings = demonstrations.ExpertSettings(fdm_file=core_assets.shipped(core_assets.FDM), max_steps=4)
    starts = [(0.10, 0.45, 0.0), (0.05, 0.35, math.pi / 18)]
    data, summaries = demonstrations.collect_demonstrations(starts, settings, workers=1)
    assert len(data['state']) == 8 and [s['steps'] for s in summaries] == [4, 4]
    np.testing.assert_array_equal(data['episode'], [0] * 4 + [1] * 4)
    np.testing.assert_allclose(data['features'], features(data['state'], data['reference']))
    assert np.all((data['action'] >= 200.0) & (data['action'] <= 900.0))
    np.testing.assert_allclose(data['state'][0], [100.0, 450.0, 0, 0, 0, 0])
    # the reference is GetRef's point for each state, with the expert's L = 20 mm and w_h
    for s, ref in zip(data['state'], data['reference']):
        np.testing.assert_array_equal(ref, PATH_MM[get_ref(PATH_MM, s[:3], 20.0, 100.0)[1]])
    demonstrations.save(str(tmp_path / 'd.npz'), data, starts, settings)
    back, back_starts, meta = demonstrations.load(str(tmp_path / 'd.npz'))
    np.testing.assert_array_equal(back['action'], data['action'])
    assert meta['expert']['gmpc'] == {'lookahead': 0.02} and meta['count'] == 8
    np.testing.assert_allclose(back_starts, starts)


def test_a_contouring_expert_records_getrefs_point_not_its_own_reference():
    """The contouring G-MPC's reference is its first predicted state's projection; the ILC steers by GetRef's
    point L ahead, so that is what its demonstrations hold, with the contouring expert's actions."""
    settings = demonstrations.ExpertSettings(fdm_file=core_assets.shipped(core_assets.FDM), max_steps=3,
                                             gmpc={'lookahead': 0.02, 'cost': 'contouring'})
    data, _ = demonstrations.collect_demonstrations([(0.10, 0.40, 0.0)], settings, workers=1)
    for s, ref in zip(data['state'], data['reference']):
        np.testing.assert_array_equal(ref, PATH_MM[get_ref(PATH_MM, s[:3], 20.0, 100.0)[1]])
    look, _ = demonstrations.collect_demonstrations(
        [(0.10, 0.40, 0.0)], demonstrations.ExpertSettings(fdm_file=settings.fdm_file, max_steps=3), workers=1)
    assert not np.allclose(data['action'][0], look['action'][0], atol=1.0)   # another expert: other actions


def test_contouring_files_are_named_apart_from_the_look_ahead_ones():
    assert assets.for_cost(assets.ILC_DAGGER, 'lookahead') == 'ilc_dagger.pt'
    assert assets.for_cost(assets.ILC_DAGGER, 'contouring') == 'ilc_dagger_contouring.pt'
    assert assets.for_cost(assets.DAGGER_DEMONSTRATIONS, 'contouring') == 'dagger_demonstrations_contouring.npz'


def test_the_paper_grid_has_27_starts():
    g = demonstrations.grid_starts()
    assert len(g) == 27 and len(set(g)) == 27
    assert {s[0] for s in g} == {0.05, 0.10, 0.15} and {s[1] for s in g} == {0.35, 0.40, 0.45}


@pytest.mark.parametrize('name', [assets.ILC_BC, assets.ILC_DAGGER])
def test_shipped_ilc_follows_the_paper_case(name):
    """The paper's ILC example (4.60 mm), on the learned-FDM simulation (docs/results.md)."""
    _, policy = load(assets.shipped(name))
    model = fdm.load(core_assets.shipped(core_assets.FDM))
    (summary, _), = demonstrations.evaluate(lambda: IlcController(policy), [demonstrations.PAPER_CASE], model,
                                            PATH_M)
    assert summary['reached_end'] and summary['rmse_mm'] <= 4.6


def test_the_evaluation_pairs_each_shipped_ilc_with_the_g_mpc_it_imitates():
    from fish_ilc import evaluate
    model = fdm.load(core_assets.shipped(core_assets.FDM))
    ctrls, settings = evaluate.controllers(model)
    assert set(ctrls) == {'gmpc', 'bc', 'dagger', 'gmpc_contouring', 'bc_contouring', 'dagger_contouring'}
    assert settings.values()['cost'] == 'lookahead'
    assert ctrls['gmpc']().values['cost'] == 'lookahead' and ctrls['gmpc_contouring']().values['cost'] == 'contouring'
    for name in ('bc', 'dagger', 'bc_contouring', 'dagger_contouring'):
        expert = ctrls[name]().policy.meta['expert']
        assert expert.get('cost', 'lookahead') == ('contouring' if name.endswith('contouring') else 'lookahead')
        assert expert['lookahead_m'] == 0.02       # the ILC's input: GetRef's point 20 mm ahead, either way
