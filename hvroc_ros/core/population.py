"""A population of LQS participants: log-normal spreads around a median subject (pure).

Each of the 12 identified parameters of :mod:`hvroc_ros.core.isoc` (Q_N[v], Q_N[f], R,
sigma_1..sigma_9; Q_N[p - p_ref] stays 1, the grid and the plant are the median's) is drawn
independently as ``median * exp(spread * z)``, z ~ N(0, 1): ``spread`` is the standard deviation
of the natural log of the parameter across people. The spreads are assumptions (config
population.yaml says which); nothing here was measured on a population.
"""

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from hvroc_ros.core.exceptions import ParameterError
from hvroc_ros.core.human import SubjectParameters
from hvroc_ros.core.isoc import PARAMETER_NAMES, parameters_to_vector, vector_to_parameters


@dataclass(frozen=True)
class Population:
    """Median subject and the log-normal spread of each identified parameter.

    Attributes
    ----------
    median : SubjectParameters
    spread : (12,) ndarray
        Standard deviation of ln(parameter) across participants, in PARAMETER_NAMES order, >= 0.
    """

    median: SubjectParameters
    spread: np.ndarray

    def __post_init__(self) -> None:
        spread = np.asarray(self.spread, dtype=float)
        if spread.shape != (len(PARAMETER_NAMES),):
            raise ParameterError(f'spread: expected {len(PARAMETER_NAMES)} values, got '
                                 f'{spread.shape}')
        bad = [name for name, value in zip(PARAMETER_NAMES, spread, strict=True)
               if not np.isfinite(value) or value < 0]
        if bad:
            raise ParameterError(f'spread: must be finite and >= 0: {", ".join(bad)}')
        parameters_to_vector(self.median)  # every median parameter must be > 0
        spread.setflags(write=False)
        object.__setattr__(self, 'spread', spread)


def spread_from_mapping(spread: Mapping[str, float]) -> np.ndarray:
    """Return the (12,) spread vector of a mapping by parameter name (every name required).

    Raises
    ------
    ParameterError
        Naming a missing or unknown parameter.
    """
    missing = [name for name in PARAMETER_NAMES if name not in spread]
    unknown = [name for name in spread if name not in PARAMETER_NAMES]
    if missing or unknown:
        raise ParameterError(
            'spread: ' + '; '.join(filter(None, (
                f'missing {", ".join(missing)}' if missing else '',
                f'unknown {", ".join(map(str, unknown))}' if unknown else '',
            ))))
    return np.array([spread[name] for name in PARAMETER_NAMES], dtype=float)


def draw_subject(population: Population, rng: np.random.Generator) -> SubjectParameters:
    """Draw one participant's true parameters.

    Parameters
    ----------
    population : Population
    rng : numpy.random.Generator
        12 standard normals are drawn from it.

    Returns
    -------
    SubjectParameters
        On the median's grid, reach and plant.
    """
    z = rng.standard_normal(len(PARAMETER_NAMES))
    theta = parameters_to_vector(population.median) + population.spread * z / np.log(10.0)
    return vector_to_parameters(theta, population.median)
