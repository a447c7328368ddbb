"""The private file writer: modes whatever the umask, atomicity, one-line errors."""

import errno
import json
import os
import stat
from pathlib import Path

import numpy as np
import pytest

from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.io.files import (
    FileError,
    atomic_writer,
    open_private,
    private_dir,
    write_bytes,
    write_json,
    write_text,
)


def mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.fixture
def permissive_umask():
    previous = os.umask(0o022)
    yield
    os.umask(previous)


def entries(folder):
    return sorted(p.name for p in Path(folder).iterdir())


def test_private_dir_creates_every_missing_folder_0700(tmp_path, permissive_umask):
    leaf = tmp_path / 'a' / 'b' / 'c'
    assert private_dir(leaf) == leaf
    for folder in (tmp_path / 'a', tmp_path / 'a' / 'b', leaf):
        assert mode(folder) == 0o700, folder


def test_private_dir_leaves_an_existing_folder_as_it_is(tmp_path):
    folder = tmp_path / 'shared'
    folder.mkdir()
    folder.chmod(0o750)
    private_dir(folder)
    assert mode(folder) == 0o750
    with pytest.raises(FileError, match='exists already') as error:
        private_dir(folder, exist_ok=False)
    assert error.value.errno == errno.EEXIST


@pytest.mark.parametrize('write', [
    lambda p: write_text(p, 'text é\n'),
    lambda p: write_bytes(p, b'\x00\x01'),
    lambda p: write_json(p, {'a': [1, 2]}, indent=2),
    lambda p: write_text(p, 'no sync', fsync=False),
])
def test_writers_give_0600_and_replace_an_open_file(tmp_path, permissive_umask, write):
    path = tmp_path / 'out.dat'
    path.write_text('old')
    path.chmod(0o644)
    assert write(path) == path
    assert mode(path) == 0o600
    assert path.read_bytes() != b'old'
    assert entries(tmp_path) == ['out.dat']


def test_write_json_content_ends_with_a_newline(tmp_path):
    path = write_json(tmp_path / 'x.json', {'é': 1}, ensure_ascii=False)
    assert path.read_text(encoding='utf-8') == '{"é": 1}\n'
    with pytest.raises(TypeError):
        write_json(path, {'bad': object()})
    assert json.loads(path.read_text()) == {'é': 1}


def test_atomic_writer_streams_numpy_and_text(tmp_path, permissive_umask):
    with atomic_writer(tmp_path / 'a.npz') as stream:
        np.savez(stream, x=np.arange(3))
    with np.load(tmp_path / 'a.npz') as archive:
        assert archive['x'].tolist() == [0, 1, 2]
    with atomic_writer(tmp_path / 'b.txt', binary=False) as stream:
        stream.write('line\n')
    assert (tmp_path / 'b.txt').read_text() == 'line\n'
    assert mode(tmp_path / 'a.npz') == mode(tmp_path / 'b.txt') == 0o600


@pytest.mark.parametrize('failure', [RuntimeError('mid-way'), OSError(errno.ENOSPC, 'full')])
def test_a_writer_that_raises_leaves_the_target_and_no_temporary(tmp_path, failure):
    path = tmp_path / 'keep.txt'
    path.write_text('original')
    with pytest.raises(type(failure)) as error, atomic_writer(path, binary=False) as stream:
        stream.write('half of the new content')
        stream.flush()
        raise failure
    assert path.read_text() == 'original'
    assert entries(tmp_path) == ['keep.txt']
    if isinstance(failure, OSError):  # translated, naming the path
        assert isinstance(error.value, FileError)
        assert str(error.value) == f'cannot write {path}: full'


def test_open_private_streams_0600_and_tightens_an_existing_file(tmp_path, permissive_umask):
    with open_private(tmp_path / 'node.log') as log:
        log.write('started\n')
    with open_private(tmp_path / 'node.log', 'a') as log:
        log.write('more\n')
    assert (tmp_path / 'node.log').read_text() == 'started\nmore\n'
    old = tmp_path / 'old.log'
    old.write_text('x')
    old.chmod(0o644)
    with open_private(old, 'ab') as log:
        log.write(b'y')
    assert mode(tmp_path / 'node.log') == mode(old) == 0o600
    with pytest.raises(FileError) as error:
        open_private(old, 'x')
    assert error.value.errno == errno.EEXIST
    with pytest.raises(ValueError, match='mode'):
        open_private(old, 'r')


def one_line(error):
    text = str(error.value)
    assert '\n' not in text and text.startswith('cannot ')
    assert isinstance(error.value, HvrocError) and isinstance(error.value, OSError)
    return text


def test_a_parent_that_is_a_file(tmp_path):
    (tmp_path / 'file').write_text('x')
    with pytest.raises(FileError) as error:
        private_dir(tmp_path / 'file' / 'sub')
    assert one_line(error) == (
        f'cannot create folder {tmp_path}/file/sub: {tmp_path}/file: a file of that name exists'
    )
    with pytest.raises(FileError) as error:
        write_text(tmp_path / 'file' / 'x.txt', 'x')
    assert one_line(error) == f'cannot write {tmp_path}/file/x.txt: Not a directory'


def test_a_missing_folder(tmp_path):
    with pytest.raises(FileError) as error:
        write_text(tmp_path / 'missing' / 'x.txt', 'x')
    assert one_line(error) == f'cannot write {tmp_path}/missing/x.txt: No such file or directory'
    assert error.value.errno == errno.ENOENT
    with pytest.raises(FileError) as error:
        open_private(tmp_path / 'missing' / 'x.log')
    assert 'cannot open' in one_line(error)


@pytest.mark.skipif(os.geteuid() == 0, reason='root writes into a 0o500 folder')
def test_a_read_only_folder_for_a_normal_user(tmp_path):
    folder = tmp_path / 'ro'
    folder.mkdir(mode=0o500)
    try:
        with pytest.raises(FileError, match='Permission denied'):
            write_text(folder / 'x.txt', 'x')
        with pytest.raises(FileError, match='Permission denied'):
            private_dir(folder / 'sub')
    finally:
        folder.chmod(0o700)


def _unwritable_for_root():
    """A folder in which even root cannot create anything (sysfs refuses mkdir), or None."""
    for folder in (Path('/sys'), Path('/proc')):
        if folder.is_dir():
            try:
                (folder / 'hvroc_probe').mkdir()
            except OSError:
                return folder
            (folder / 'hvroc_probe').rmdir()
    return None


def test_a_folder_nobody_can_write_into(tmp_path):
    folder = _unwritable_for_root()
    if folder is None:
        pytest.skip('no folder here refuses root')
    leaf = folder / 'hvroc_test' / 'sub'
    with pytest.raises(FileError) as error:
        private_dir(leaf)
    assert one_line(error).startswith(f'cannot create folder {leaf}: {folder}/hvroc_test: ')
    with pytest.raises(FileError) as error:
        write_bytes(folder / 'hvroc_test.bin', b'x')
    assert one_line(error).startswith(f'cannot write {folder}/hvroc_test.bin: ')
