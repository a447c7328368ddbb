"""One place for argument validation of the core's public functions."""

import numpy as np

from hvroc_ros.core.exceptions import DimensionError, ParameterError


def as_array(value: object, shape: tuple[int | None, ...], name: str) -> np.ndarray:
    """Return ``value`` as a finite float array of ``shape``; ``None`` entries match any size.

    Raises
    ------
    DimensionError
        If the shape does not match; the message shows expected and found shapes.
    ParameterError
        If an entry is NaN or infinite.
    """
    array = np.asarray(value, dtype=float)
    # The exact match first: the robot chain checks a configuration at every step.
    if array.shape != shape and (array.ndim != len(shape) or any(
        want is not None and want != got for want, got in zip(shape, array.shape, strict=False)
    )):
        expected = '(' + ', '.join('*' if s is None else str(s) for s in shape) + ')'
        raise DimensionError(f'{name}: expected shape {expected} but found {array.shape}')
    if not np.isfinite(array).all():
        raise ParameterError(f'{name}: contains NaN or infinite values')
    return array


def check_symmetric_psd(matrix: np.ndarray, name: str) -> None:
    """Raise ParameterError unless ``matrix`` is symmetric positive semidefinite.

    ``matrix`` may be one (a, a) matrix or a stack (t, a, a); a stack is checked in one batched
    eigenvalue call and a failure names the matrix, ``name[t]``.
    """
    stack = matrix[np.newaxis] if matrix.ndim == 2 else matrix
    scale = np.maximum(np.linalg.norm(stack, 1, axis=(-2, -1)), np.finfo(float).tiny)
    tolerance = 100 * np.spacing(scale)
    asymmetric = np.max(np.abs(stack - np.swapaxes(stack, -1, -2)), axis=(-2, -1)) > tolerance
    indefinite = np.min(np.linalg.eigvalsh(stack), axis=-1) < -1e-10 * scale
    for failed, what in ((asymmetric, 'symmetric'), (indefinite, 'positive semidefinite')):
        if failed.any():
            where = name if matrix.ndim == 2 else f'{name}[{int(np.argmax(failed))}]'
            raise ParameterError(f'{where}: must be {what}')


def check_positive(value: float, name: str) -> float:
    """Return ``value`` as float if finite and > 0, else raise ParameterError."""
    number = float(value)
    if not np.isfinite(number) or number <= 0:
        raise ParameterError(f'{name}: must be a finite number > 0, got {value!r}')
    return number
