"""The one way the package writes files: owner-only, and atomic where a reader may look.

A study folder holds participant data (pseudonymised, still personal data), so every folder this
module creates is 0o700 and every file 0o600, whatever the umask: modes are set explicitly after
creation, because ``mkdir`` and ``open`` only ever remove bits through the umask. Files that are
read while the study runs or after a crash (sidecars, metadata, models, gains, figures, the
report) are replaced atomically: a temporary file in the same folder, fsync, ``os.replace``, fsync
of the folder, so a reader sees the old or the new content and never a torn one. Streams (logs,
an MCAP being recorded) are opened with :func:`open_private`. Errors become one-line
:class:`FileError` messages naming the path.
"""

import json
import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from errno import EEXIST
from pathlib import Path
from typing import IO, Any

from hvroc_ros.core.exceptions import HvrocError

FILE_MODE = 0o600
DIR_MODE = 0o700
_OPEN_FLAGS = {'w': os.O_TRUNC, 'a': os.O_APPEND, 'x': os.O_EXCL}


class FileError(HvrocError, OSError):
    """A file or folder cannot be created or written; one line naming the path and the reason.

    ``errno`` and ``filename`` are those of the underlying :class:`OSError`, so callers can still
    tell, e.g., an existing path (``errno.EEXIST``) from a permission problem.
    """

    def __init__(self, message: str, *, errno: int | None = None, path: object = None) -> None:
        super().__init__(message)
        self.errno = errno
        self.filename = None if path is None else str(path)

    def __str__(self) -> str:
        return str(self.args[0])

    @classmethod
    def of(cls, action: str, path: object, error: OSError) -> 'FileError':
        """Translate ``error`` into ``cannot <action> <path>: <reason>``."""
        if isinstance(error, FileError):
            return error
        reason = error.strerror or str(error) or type(error).__name__
        return cls(f'cannot {action} {path}: {reason}', errno=error.errno, path=path)


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def private_dir(path: str | os.PathLike, *, exist_ok: bool = True) -> Path:
    """Create folder ``path`` and its missing parents, each one it creates with mode 0o700.

    An existing folder is left as it is (its owner chose its mode); the parent of each new folder
    is fsynced so that the folder survives a power loss like the files later written into it.

    Parameters
    ----------
    path : str or os.PathLike
    exist_ok : bool
        False to refuse an existing leaf (``FileError`` with ``errno.EEXIST``), e.g. a bag
        directory, which is never reused.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    FileError
        If a parent is a file, a folder is not writable, the leaf exists as a file, ...
    """
    path = Path(path)

    def failure(folder: Path, reason: str, code: int | None) -> FileError:
        where = '' if folder == path else f'{folder}: '
        return FileError(f'cannot create folder {path}: {where}{reason}', errno=code, path=folder)

    missing = []
    try:
        for folder in (path, *path.parents):
            if folder.is_dir():
                break
            missing.append(folder)
    except OSError as error:  # a parent that cannot be searched
        raise failure(folder, error.strerror or str(error), error.errno) from None
    if not missing and not exist_ok:
        raise failure(path, 'it exists already', EEXIST)
    for folder in reversed(missing):
        try:
            folder.mkdir(mode=DIR_MODE)
            os.chmod(folder, DIR_MODE)  # mkdir's mode went through the umask
            _fsync_dir(folder.parent)
        except FileExistsError as error:  # a file, or a folder made meanwhile by someone else
            if not folder.is_dir():
                raise failure(folder, 'a file of that name exists', error.errno) from None
            if folder == path and not exist_ok:
                raise failure(path, 'it exists already', EEXIST) from None
        except OSError as error:
            raise failure(folder, error.strerror or str(error), error.errno) from None
    return path


@contextmanager
def _replacing(path: Path, binary: bool, fsync: bool) -> Iterator[IO[Any]]:
    """Yield a stream on a 0o600 temporary next to ``path``; on success it replaces ``path``."""
    temporary = path.with_name(f'.{path.name}.{os.getpid()}.{threading.get_ident()}.tmp')
    try:
        fd = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, FILE_MODE)
    except OSError as error:
        raise FileError.of('write', path, error) from None
    try:
        with os.fdopen(fd, 'wb' if binary else 'w', encoding=None if binary else 'utf-8') as f:
            os.fchmod(f.fileno(), FILE_MODE)
            yield f
            f.flush()
            if fsync:
                os.fsync(f.fileno())
        os.replace(temporary, path)
        if fsync:
            _fsync_dir(path.parent)
    except OSError as error:
        temporary.unlink(missing_ok=True)
        raise FileError.of('write', path, error) from None
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


@contextmanager
def atomic_writer(path: str | os.PathLike, *, binary: bool = True) -> Iterator[IO[Any]]:
    """Yield a file object whose content replaces ``path`` (mode 0o600) if the block succeeds.

    For writers that want a stream (``np.savez``, ``savefig``, ``yaml.dump``, an MCAP rewrite).
    If the block raises, the temporary file is removed and ``path`` is untouched.

    Raises
    ------
    FileError
        If the temporary file cannot be created, written, synced or moved into place.
    """
    with _replacing(Path(path), binary, fsync=True) as stream:
        yield stream


def write_bytes(path: str | os.PathLike, data: bytes, *, fsync: bool = True) -> Path:
    """Replace ``path`` atomically with ``data`` (mode 0o600); return the path.

    ``fsync=False`` skips the syncs, for derived files that a crash may lose (rewritten anyway).

    Raises
    ------
    FileError
    """
    path = Path(path)
    with _replacing(path, True, fsync) as stream:
        stream.write(data)
    return path


def write_text(path: str | os.PathLike, text: str, *, fsync: bool = True) -> Path:
    """Replace ``path`` atomically with ``text`` in UTF-8 (mode 0o600); return the path.

    Raises
    ------
    FileError
    """
    return write_bytes(path, text.encode('utf-8'), fsync=fsync)


def write_json(
    path: str | os.PathLike, obj: Any, *, fsync: bool = True, **json_kwargs: Any
) -> Path:
    """Replace ``path`` atomically with ``obj`` as JSON plus a final newline (mode 0o600).

    ``json_kwargs`` go to :func:`json.dumps` (``indent``, ``ensure_ascii``, ``sort_keys``, ...).
    The object is serialised before the file is touched, so a non-serialisable value leaves it.

    Raises
    ------
    FileError
    TypeError, ValueError
        From :func:`json.dumps`.
    """
    return write_text(path, json.dumps(obj, **json_kwargs) + '\n', fsync=fsync)


def open_private(path: str | os.PathLike, mode: str = 'w') -> IO[Any]:
    """Open a stream for writing (a log, a bag being recorded), created or made mode 0o600.

    Not atomic: for files written as they grow. ``mode`` is ``w``, ``a`` or ``x`` (exclusive),
    optionally with ``b`` and ``+``; text streams are UTF-8.

    Raises
    ------
    ValueError
        For a mode that does not write.
    FileError
        If the file cannot be created or opened (``errno.EEXIST`` for an existing one with ``x``).
    """
    kind = mode.replace('b', '').replace('+', '')
    if kind not in _OPEN_FLAGS or len(set(mode)) != len(mode):
        raise ValueError(f"open_private: mode must be w, a or x (with b or +), not {mode!r}")
    flags = _OPEN_FLAGS[kind] | os.O_CREAT | os.O_CLOEXEC
    flags |= os.O_RDWR if '+' in mode else os.O_WRONLY
    try:
        fd = os.open(path, flags, FILE_MODE)
    except OSError as error:
        raise FileError.of('open', path, error) from None
    try:
        os.fchmod(fd, FILE_MODE)  # the umask filtered a new file's mode; an old file kept its own
        return os.fdopen(fd, mode, encoding=None if 'b' in mode else 'utf-8')
    except OSError as error:
        os.close(fd)
        raise FileError.of('open', path, error) from None
