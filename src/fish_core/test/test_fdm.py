import numpy as np
import pytest
import torch

from fish_core import assets, dataset, fdm
from fish_core.fdm_train import evaluate, split, train


@pytest.fixture(scope='module')
def shipped_data():
    return dataset.load(assets.shipped(assets.DATASET))


def test_training_lowers_the_loss(shipped_data):
    data, _ = shipped_data
    small = {k: v[:120] for k, v in data.items()}
    model, report = train(small, epochs=40, seed=3, progress=False)
    assert report['train_mse'] < 0.6 * report['initial_train_mse']
    assert report['val_mse'] < report['val_baseline_mse']


def test_shipped_model_meets_validation_bound_on_shipped_data(shipped_data):
    data, _ = shipped_data
    model = fdm.load(assets.shipped(assets.FDM))
    meta = model.meta
    # the model was trained on exactly the shipped file
    assert meta['datasets'][0]['sha256'] == dataset.file_sha256(assets.shipped(assets.DATASET))
    _, held_out = split(data, 0.2, meta['seed'])
    mse, rmse = evaluate(model, **held_out)
    assert mse == pytest.approx(meta['val_mse'], rel=1e-4)
    assert mse < 0.25                         # standardised; predicting the mean gives ~1
    assert rmse['x'] < 2.5 and rmse['y'] < 2.0   # mm per step
    assert rmse['theta'] < 0.06                  # rad per step


def test_model_file_round_trip_and_errors(tmp_path):
    torch.manual_seed(0)
    m = fdm.FDM()
    f = tmp_path / 'm.pt'
    m.save(str(f), {'note': 'x'})
    back = fdm.load(str(f))
    s, a = torch.randn(4, 6), torch.rand(4, 2) * 700 + 200
    torch.testing.assert_close(back(s, a), m(s, a))
    assert back.meta == {'note': 'x'}
    (tmp_path / 'bad.pt').write_bytes(b'not a model')
    with pytest.raises(fdm.ModelError):
        fdm.load(str(tmp_path / 'bad.pt'))
    with pytest.raises(fdm.ModelError):
        fdm.load(str(tmp_path / 'missing.pt'))


def test_action_normalisation_is_the_papers():
    np.testing.assert_allclose(fdm.normalize_action(np.array([200.0, 900.0])), [0.0, 1.0])
    np.testing.assert_allclose(fdm.denormalize_action(fdm.normalize_action(np.array([550.0]))), [550.0])


def test_dataset_errors(tmp_path):
    with pytest.raises(dataset.DatasetError):
        dataset.load(str(tmp_path / 'missing.npz'))
    np.savez(tmp_path / 'other.npz', x=np.zeros(3))
    with pytest.raises(dataset.DatasetError, match='missing'):
        dataset.load(str(tmp_path / 'other.npz'))
