"""File-level workflows shared by the ``hvroc`` subcommands and the study procedure.

Each step reads its inputs from files and writes its outputs atomically, so that a study can stop
between any two steps and resume: bags -> identified subject file, subject file -> gains file.
"""

import importlib
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from hvroc_ros.analysis.figures import plot_trials
from hvroc_ros.analysis.segment import TrialSet, segment
from hvroc_ros.contract import DEFAULT_SUBJECT_FILE
from hvroc_ros.core.exceptions import HvrocError
from hvroc_ros.core.human import SubjectParameters, solve_human
from hvroc_ros.core.hvroc import HvrocResult, ratios_with_gains, synthesize_variants
from hvroc_ros.core.isoc import (
    IdentificationResult,
    IdentificationSettings,
    identify,
    trial_moments,
)
from hvroc_ros.core.metrics import time_to_target
from hvroc_ros.core.plant import P_REF, P
from hvroc_ros.io.bag import require_closed
from hvroc_ros.io.gains_file import load_gains, save_gains
from hvroc_ros.io.hvroc_config import load_hvroc_settings, load_hvroc_variants
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.session_layout import sha256_file
from hvroc_ros.io.subject_file import load_subject, save_subject

PAPER_TRANSITION = (-0.12, 0.12)


class IdentifyError(HvrocError, ValueError):
    """The bags cannot be identified from (another grid, too short trials, ...)."""


def _bag_hashes(bags: list[Path]) -> dict[str, str]:
    return {
        str(mcap): sha256_file(mcap) for bag in bags for mcap in sorted(Path(bag).glob('*.mcap'))
    }


def load_wait_libraries() -> None:
    """Import the libraries that the identification and the synthesis load on first use.

    The command line starts without scipy.linalg, scipy.optimize and threadpoolctl. A study
    imports them before its human-only block, so that the participant does not wait for the
    imports between the blocks, and the synthesis's forked process inherits them.
    """
    for name in ('scipy.linalg', 'scipy.optimize', 'threadpoolctl'):
        importlib.import_module(name)


def identification_steps(settings: IdentificationSettings | None = None) -> int:
    """Return the most steps identification reports (cost and noise per alternation, then one)."""
    return 2 * (settings or IdentificationSettings()).max_outer + 1


def identify_from_bags(
    bags: list[Path],
    out: Path,
    *,
    start_file: Path | None = None,
    transition: tuple[float, float] = PAPER_TRANSITION,
    horizon: int | None = None,
    plot: Path | None = None,
    figure: bool = True,
    report: Callable[[str], None] = print,
    settings: IdentificationSettings | None = None,
    progress: Callable[[int], None] | None = None,
    workers: int = 1,
) -> IdentificationResult:
    """Identify the LQS model from the human-only trials of ``bags`` and write it to ``out``.

    Writes the subject file (with an ``identification`` block: fit quality, poorly identifiable
    parameters, flat directions, bag hashes, trial count) and a data-vs-model figure (``plot``,
    default ``out`` with ``.png``). Nothing is written if any check or the fit fails.
    ``figure=False`` leaves the figure to :func:`plot_identification`: a study draws it once the
    participant no longer waits for the gains.
    ``settings`` are the fit's upper level (default: :class:`IdentificationSettings`).
    ``progress`` is told after each step how many of :func:`identification_steps` are done
    (all of them after the last, also when the alternation stopped early). ``workers``: as for
    :func:`identify` (the same result for any).

    Raises
    ------
    SegmentationError, IdentifyError, ParameterError
        No human-only trials of ``transition``, another dt, fewer than 5 trials, ...
    UnclosedBagError
        A bag whose recorder was killed (before anything is loaded).
    """
    for bag in bags:
        require_closed(bag)
    start = load_subject(start_file or config_file(DEFAULT_SUBJECT_FILE)).subject
    trials = segment(bags, condition='human', transition=transition)[0]
    if abs(trials.dt - start.dt) > 1e-12:
        raise IdentifyError(
            f'the bags are sampled at dt = {trials.dt} s but the start model at {start.dt} s'
        )
    samples = trials.data.shape[1]
    N = horizon or samples
    if N > samples:
        raise IdentifyError(f'--horizon {N}: the trials have only {samples} samples')
    start = replace(start, horizon=N, reach=trials.reach)
    data = trial_moments(trials.data[:, :N])
    report(
        f'identifying from {data.n_trials} human-only trials {trials.start:+.2f} -> '
        f'{trials.target:+.2f} m, N = {N}, dt = {trials.dt} s'
        + (f' ({trials.excluded} marked invalid left out)' if trials.excluded else '')
    )

    done, total = 0, identification_steps(settings)

    def step_done(entry: dict[str, Any]) -> None:
        nonlocal done
        done = total if entry['step'] == 'trajectory' else done + 1
        report(
            f'  outer {entry["outer"]} {entry["step"]:5s} objective {entry["objective"]:.6g} '
            f'({entry["seconds"]:.1f} s)'
        )
        if progress is not None:
            progress(done)

    started = time.perf_counter()
    result = identify(data, start, settings, progress=step_done, workers=workers)
    elapsed = time.perf_counter() - started
    metadata = {
        'identification': {
            'method': (
                'bi-level ISOC (alternating cost/noise steps, then the trajectory '
                'quasi-likelihood by Fisher scoring), hvroc_ros'
            ),
            'trials': data.n_trials,
            'transition': [trials.start, trials.target],
            'bags': _bag_hashes(bags),
            'mean_rmse': result.mean_rmse,
            'var_relative_rmse': result.var_relative_rmse,
            'poorly_identifiable': result.poorly_identifiable,
            'log10_standard_error': result.log10_standard_error,
            'flat_directions': result.flat_directions,
            'evaluations': result.evaluations,
            'seconds': round(elapsed, 2),
        }
    }
    plot = plot or out.with_suffix('.png')
    if figure:
        plot_identification(plot, trials, result.subject)
    save_subject(out, result.subject, metadata)
    report(
        f'mean RMSE p {1e3 * result.mean_rmse["p"]:.2f} mm, variance relative RMSE p '
        f'{result.var_relative_rmse["p"]:.3f}; poorly identifiable: '
        f'{", ".join(result.poorly_identifiable) or "none"}; {elapsed:.1f} s; '
        f'wrote {out}' + (f' and {plot}' if figure else '')
    )
    return result


def plot_identification(plot: Path, trials: TrialSet, subject: SubjectParameters) -> None:
    """Draw the data-vs-model figure of an identification.

    The recorded positions of the human-only ``trials`` the identification read, over the
    samples it fitted (``subject.horizon``), with the mean and variance of ``subject``'s model.
    """
    N = subject.horizon
    model = solve_human(subject).moments
    plot_trials(
        plot,
        np.arange(N) * trials.dt,
        trials.data[:, :N, 0],
        title=f'human-only trials and the identified model ({trials.data.shape[0]} trials)',
        model={'mean': {'p': model.mean[:, 0]}, 'var': {'p': model.cov[:, 0, 0]}},
    )


def synthesis_steps(
    variability: str, *, config: Path | None = None, overrides: dict[str, Any] | None = None
) -> int:
    """Return the steps synthesis reports: each generation of the search, then the polish."""
    settings = load_hvroc_settings(config or config_file('hvroc.yaml'), variability, overrides)
    return settings.maxiter + 1


def synthesize_to_file(
    subject_file: Path,
    variability: str,
    out: Path,
    *,
    config: Path | None = None,
    overrides: dict[str, Any] | None = None,
    progress: Callable[[int], None] | None = None,
) -> tuple[HvrocResult, dict[str, Any]]:
    """Synthesise HVROC gains for a subject file and write the gains file ``out``.

    ``progress`` is told after each generation and after the polish how many of
    :func:`synthesis_steps` are done.

    Returns
    -------
    result : HvrocResult
    metadata : dict
        What the gains file records besides the arrays (weights, objective, ratios, settings,
        time to target, wall time).
    """
    return synthesize_to_files(subject_file, {variability: out}, config=config,
                               overrides=overrides, progress=progress)[variability]


def synthesize_to_files(
    subject_file: Path,
    outs: dict[str, Path],
    *,
    config: Path | None = None,
    overrides: dict[str, Any] | None = None,
    workers: int = 1,
    progress: Callable[[int], None] | None = None,
) -> dict[str, tuple[HvrocResult, dict[str, Any]]]:
    """Synthesise the gains of each variability in ``outs`` for a subject file; write each file.

    The variants run side by side in up to ``workers`` processes, with the results they have
    one after the other (:func:`synthesize_variants`); ``progress`` is told the steps done over
    all of them (the sum of their :func:`synthesis_steps`). Each file's wall time is that of
    the variants synthesised together.

    Returns
    -------
    dict
        Per variability, the result and metadata :func:`synthesize_to_file` returns.
    """
    subject = load_subject(subject_file).subject
    settings = load_hvroc_variants(config or config_file('hvroc.yaml'), outs, overrides)
    started = time.perf_counter()
    model = solve_human(subject)
    results = synthesize_variants(model, settings, workers=workers, progress=progress)
    elapsed = time.perf_counter() - started
    reach = model.problem.x0[P_REF]
    made = {}
    for variability, result in results.items():
        metadata = {
            'variability': variability,
            'weights_log10': result.log10_weights.tolist(),
            'weights_names': ['q_p', 'q_v', 'q_pN', 'q_vN'],
            'r_A': 1.0,
            'objective': result.objective,
            'ratios': result.ratios.__dict__,
            'time_to_target': time_to_target(result.moments.mean[:, P], reach, subject.dt),
            'settings': {
                name: (value.tolist() if hasattr(value, 'tolist') else value)
                for name, value in settings[variability].__dict__.items()
            },
            'subject_file': str(subject_file),
            'evaluations': result.evaluations,
            'seconds': elapsed,
        }
        save_gains(outs[variability], result.gains, subject, metadata)
        made[variability] = (result, metadata)
    return made


def predicted_peak_ratios(
    gains_file: Path,
    variability: str,
    model_subject: Path,
    true_subject: Path,
    *,
    config: Path | None = None,
    overrides: dict[str, Any] | None = None,
) -> dict[str, float]:
    """Return the peak-variance ratio a gains file predicts with its model and with the truth.

    ``identified``: with the subject the gains were synthesised for (``model_subject``);
    ``true``: the same gains acting with another human (``true_subject``, e.g. the simulated
    participant's parameters); both from the exact coupled moments, with the synthesis settings
    of :func:`synthesize_to_file` (``config``, ``variability``, ``overrides``).
    """
    settings = load_hvroc_settings(config or config_file('hvroc.yaml'), variability, overrides)
    subject = load_subject(model_subject).subject
    model = solve_human(subject)
    gains = load_gains(gains_file, subject).gains
    truth = solve_human(load_subject(true_subject).subject)
    return {
        'identified': ratios_with_gains(model, settings, gains).peak_var,
        'true': ratios_with_gains(truth, settings, gains).peak_var,
    }
