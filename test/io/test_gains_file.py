from dataclasses import replace

import numpy as np
import pytest

from hvroc_ros.core.automation import AutomationGains
from hvroc_ros.core.plant import PlantParameters
from hvroc_ros.io.gains_file import GainsFileError, load_gains, save_gains
from test.core.reference import PAPER_SUBJECT


def _gains(steps=99, seed=0):
    rng = np.random.default_rng(seed)
    shapes = ((steps, 1, 5), (steps, 5, 2), (steps, 1, 5))
    return AutomationGains(*(rng.normal(size=shape) for shape in shapes))


def test_round_trip_keeps_arrays_and_metadata(tmp_path):
    path = tmp_path / 'high.npz'
    gains = _gains()
    save_gains(path, gains, PAPER_SUBJECT, {'variability': 'high', 'objective': 0.25})
    loaded = load_gains(path, PAPER_SUBJECT)
    for name in ('L_A', 'K_A', 'L_H'):
        np.testing.assert_array_equal(getattr(loaded.gains, name), getattr(gains, name))
    assert loaded.metadata['variability'] == 'high'
    assert loaded.metadata['horizon'] == 100
    assert loaded.metadata['dt'] == 0.01


@pytest.mark.parametrize(
    ('other', 'message'),
    [
        (replace(PAPER_SUBJECT, R=1e-8), 'subject hash'),
        (replace(PAPER_SUBJECT, plant=PlantParameters(dt=0.005)), 'subject hash'),
        (replace(PAPER_SUBJECT, horizon=150), 'subject hash'),
    ],
)
def test_gains_for_another_subject_are_refused(tmp_path, other, message):
    path = tmp_path / 'gains.npz'
    save_gains(path, _gains(), PAPER_SUBJECT)
    with pytest.raises(GainsFileError, match=f'made for another subject model \\({message}'):
        load_gains(path, other)


def test_unreadable_file_is_refused(tmp_path):
    path = tmp_path / 'gains.npz'
    path.write_bytes(b'not a zip archive')
    with pytest.raises(GainsFileError, match='not a readable gains file'):
        load_gains(path)
