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


def _archive(path, metadata, **arrays):
    import json

    shapes = {'L_A': (99, 1, 5), 'K_A': (99, 5, 2), 'L_H': (99, 1, 5)}
    stored = {name: np.zeros(shape) for name, shape in shapes.items()}
    np.savez(path, metadata=np.array(json.dumps(metadata)), **(stored | arrays))


HEADER = {'dt': 0.01, 'horizon': 100, 'subject_hash': 'x'}


@pytest.mark.parametrize(
    ('write', 'message'),
    [
        (lambda p: p.write_bytes(b''), 'not a readable gains file'),
        (lambda p: (save_gains(p, _gains(), PAPER_SUBJECT),
                    p.write_bytes(p.read_bytes()[:200])), 'not a readable gains file'),
        (lambda p: np.save(p.with_suffix('.npy'), np.zeros(3)) or
         p.with_suffix('.npy').rename(p), 'a single array'),
        (lambda p: _archive(p, [1, 2]), 'metadata: expected a JSON object, got list'),
        (lambda p: _archive(p, {'dt': 0.01, 'horizon': 100}), r'metadata\.subject_hash'),
        (lambda p: _archive(p, {**HEADER, 'horizon': '100'}), r'metadata\.horizon'),
        (lambda p: _archive(p, HEADER, L_A=np.full((99, 1, 5), np.nan)), 'L_A: holds non-finite'),
        (lambda p: _archive(p, HEADER, K_A=np.zeros((98, 5, 2))), 'K_A: expected shape'),
        (lambda p: _archive(p, {**HEADER, 'horizon': 7}), 'metadata.horizon 7 but the arrays'),
    ],
    ids=['empty', 'truncated', 'npy', 'metadata list', 'no hash', 'horizon text', 'NaN',
         'shape', 'horizon mismatch'],
)
def test_malformed_files_end_as_a_gains_file_error_naming_file_and_key(tmp_path, write, message):
    path = tmp_path / 'gains.npz'
    write(path)
    with pytest.raises(GainsFileError, match=message) as info:
        load_gains(path)
    assert str(info.value).startswith(f'{path}: ')


def test_a_folder_is_refused(tmp_path):
    with pytest.raises(GainsFileError, match='it is a folder'):
        load_gains(tmp_path)
