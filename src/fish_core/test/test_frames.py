import math

import numpy as np
import pytest
import torch

from fish_core.frames import (
    body_twist_to_world_state,
    compose,
    relative_state,
    world_state_to_body_twist,
    world_to_robot,
    wrap_angle,
)


def random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0, 600, n), rng.uniform(0, 600, n), rng.uniform(-4, 4, n),
                            rng.normal(0, 20, (n, 2)), rng.normal(0, 0.5, n)])


def test_compose_inverts_relative_state():
    a, b = random_states(50, 1), random_states(50, 2)
    rel = relative_state(a, b)
    back = compose(a, rel)
    np.testing.assert_allclose(back[:, [0, 1, 3, 4, 5]], b[:, [0, 1, 3, 4, 5]], atol=1e-9)
    np.testing.assert_allclose(wrap_angle(back[:, 2] - b[:, 2]), 0.0, atol=1e-12)


def test_hand_computed_robot_frame():
    # robot at (100, 200) heading +90 deg; a point 10 mm further along +y world is 10 mm ahead (+x robot)
    s = np.array([100.0, 200.0, math.pi / 2, 0.0, 5.0, 0.1])
    nxt = np.array([100.0, 210.0, math.pi / 2 + 0.2, -3.0, 0.0, 0.2])
    rel = relative_state(s, nxt)
    np.testing.assert_allclose(rel, [10.0, 0.0, 0.2, 0.0, 3.0, 0.2], atol=1e-12)
    np.testing.assert_allclose(world_to_robot(s), [0, 0, 0, 5.0, 0.0, 0.1], atol=1e-12)


def test_torch_and_numpy_agree_and_differentiate():
    a, b = random_states(5, 3), random_states(5, 4)
    rel = relative_state(a, b)
    ta = torch.tensor(a, requires_grad=True)
    out = compose(ta, torch.tensor(rel))
    np.testing.assert_allclose(out.detach().numpy(), compose(a, rel), atol=1e-9)
    out[:, :2].sum().backward()
    assert torch.all(torch.isfinite(ta.grad))


def test_body_twist_round_trip():
    pose = np.array([0.1, 0.2, 2.5])
    twist = np.array([0.02, -0.005, 0.3])
    p, t = world_state_to_body_twist(body_twist_to_world_state(pose, twist))
    np.testing.assert_allclose(p, pose)
    np.testing.assert_allclose(t, twist, atol=1e-15)


@pytest.mark.parametrize('angle, wrapped', [(3 * math.pi, math.pi), (-0.5, -0.5), (2 * math.pi + 0.1, 0.1)])
def test_wrap_angle(angle, wrapped):
    assert abs(wrap_angle(angle) - wrapped) < 1e-12 or abs(abs(wrap_angle(angle)) - math.pi) < 1e-12
