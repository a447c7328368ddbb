import numpy as np
import pytest

from hvroc_ros.io.paths import config_file
from hvroc_ros.io.subject_file import (
    SubjectFileError,
    load_subject,
    save_subject,
    subject_hash,
)
from test.core.reference import PAPER_SUBJECT

PAPER_YAML = config_file('subject_paper.yaml').read_text()


def test_shipped_subject_file_holds_the_paper_values():
    loaded = load_subject(config_file('subject_paper.yaml')).subject
    np.testing.assert_array_equal(loaded.Q_N, PAPER_SUBJECT.Q_N)
    np.testing.assert_array_equal(loaded.sigma, PAPER_SUBJECT.sigma)
    assert loaded.R == PAPER_SUBJECT.R
    assert (loaded.dt, loaded.horizon, loaded.reach) == (0.01, 100, 0.24)
    assert subject_hash(loaded) == subject_hash(PAPER_SUBJECT)


def test_round_trip_keeps_values_metadata_and_hash(tmp_path):
    path = tmp_path / 'subject.yaml'
    save_subject(path, PAPER_SUBJECT, {'identification': {'trials': 17}})
    loaded = load_subject(path)
    assert subject_hash(loaded.subject) == subject_hash(PAPER_SUBJECT)
    assert loaded.metadata == {'identification': {'trials': 17}}


def test_hash_changes_with_any_model_value():
    from dataclasses import replace

    assert subject_hash(replace(PAPER_SUBJECT, horizon=101)) != subject_hash(PAPER_SUBJECT)
    assert subject_hash(replace(PAPER_SUBJECT, R=3.44e-9)) != subject_hash(PAPER_SUBJECT)


def test_exponent_without_dot_is_read_as_a_number(tmp_path):
    path = tmp_path / 'subject.yaml'
    path.write_text(PAPER_YAML.replace('R: 3.43e-9', 'R: 1e-9'))
    assert load_subject(path).subject.R == 1e-9


@pytest.mark.parametrize(
    ('old', 'new', 'message'),
    [
        ('sigma: [1.8e-3,', 'sigma: [-1.8e-3,', r'noise\.sigma\[0\]: standard deviation must be'),
        ('Q_N: [1.0, 0.253, 34.2, 0.0, 0.0]', 'Q_N: [1.0, 0.253, 34.2]', r'cost\.Q_N: expected 5'),
        ('R: 3.43e-9', 'R: -3.43e-9', r'cost\.R: must be > 0'),
        ('R: 3.43e-9', 'R: .nan', r'cost\.R: must be finite'),
        ('horizon: 100', 'horizon: 10.5', r'horizon: must be an integer'),
        ('dt: 0.01', 'dt: fast', r'dt: expected a number'),
        ('mass: 50.0', 'mass: 0.0', r'plant\.mass: must be > 0'),
        ('cost:', 'kost:', r'cost: missing'),
    ],
)
def test_invalid_values_name_the_key(tmp_path, old, new, message):
    path = tmp_path / 'subject.yaml'
    assert old in PAPER_YAML
    path.write_text(PAPER_YAML.replace(old, new, 1))
    with pytest.raises(SubjectFileError, match=message):
        load_subject(path)


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(SubjectFileError, match='cannot read subject file'):
        load_subject(tmp_path / 'absent.yaml')
    path = tmp_path / 'broken.yaml'
    path.write_text('dt: [0.01\nhorizon: 100\n')
    with pytest.raises(SubjectFileError, match='malformed YAML at line'):
        load_subject(path)


@pytest.mark.parametrize(
    ('content', 'message'),
    [
        (PAPER_YAML.encode() + b'# \xff\n', r'subject file is not UTF-8 text \(byte \d+\)'),
        (b'', 'top level must be a mapping'),
        (b'- 1\n', 'top level must be a mapping'),
        (PAPER_YAML.replace('horizon: 100', 'horizon: 50000000').encode(),
         r'horizon: at most 100000 samples, got 50000000 \(.* 9\.3 GiB\)'),
        (PAPER_YAML.replace('horizon: 100', 'horizon: 1').encode(), 'horizon: a horizon needs'),
        (PAPER_YAML.replace('Q_N: [1.0,', 'Q_N: [[1.0],').encode(), r'cost\.Q_N\[0\]: expected'),
        (PAPER_YAML.replace('mass: 50.0', 'mass: [50]').encode(), r'plant\.mass: expected'),
    ],
)
def test_malformed_content_ends_as_a_subject_file_error_naming_file_and_key(tmp_path, content,
                                                                           message):
    path = tmp_path / 'subject.yaml'
    path.write_bytes(content)
    with pytest.raises(SubjectFileError, match=message) as info:
        load_subject(path)
    assert str(info.value).startswith(f'{path}: ')


def test_a_folder_or_a_fifo_is_refused_without_reading(tmp_path):
    import os

    with pytest.raises(SubjectFileError, match='it is a folder'):
        load_subject(tmp_path)
    fifo = tmp_path / 'subject.yaml'
    os.mkfifo(fifo)  # reading it would block
    with pytest.raises(SubjectFileError, match='not a regular file'):
        load_subject(fifo)
