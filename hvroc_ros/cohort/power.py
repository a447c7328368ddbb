"""``hvroc power``: how often a study of P participants and R reaches detects each finding.

The approximation (stated, because a full identification per simulated participant per repeat
is unaffordable): for each reach count R a **pool** of virtual participants (as many as the
largest P of the grid) goes once through the whole procedure of :mod:`participant` (drawn from
the population, identified from R reaches, gains synthesised for the identified model). Each
repeat then draws P of the pool without replacement and simulates fresh blocks of R reaches for
them (new seeds: new sampling error, the same identification error), runs the questionnaire
stand-in and the group statistics, and records which findings were detected (every comparison
of the finding significant after Holm over the family of findings and scales, alpha 0.05). So
the between-participant spread is that of the pool, and at the largest P every repeat has the
same participants: the power there is conditional on the pool. The interval is Clopper-Pearson
over the repeats.
"""

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy  # its subpackages load on first use: the CLI starts without them

from hvroc_ros.analysis.figures import plot_power
from hvroc_ros.cohort.cluster import run_tasks
from hvroc_ros.cohort.cohort import CohortError, check_participants
from hvroc_ros.cohort.participant import (
    ParticipantTask,
    gains_from_dict,
    pseudonym,
    run_blocks,
    run_participant,
    simulate_block,
    streams,
)
from hvroc_ros.core.group_stats import ALPHA, FINDINGS, group_statistics, scale_comparisons
from hvroc_ros.core.human import solve_human
from hvroc_ros.io.files import private_dir, write_json
from hvroc_ros.io.hvroc_config import load_hvroc_variants
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.population_file import load_population
from hvroc_ros.io.subject_file import subject_from_dict
from hvroc_ros.study.procedure import ASSISTED


@dataclass(frozen=True)
class PowerSpec:
    """Settings of ``hvroc power``."""

    population: Path
    participants: tuple[int, ...]
    reaches: tuple[int, ...]
    out: Path
    repeats: int = 50
    seed: int = 0


@dataclass(frozen=True)
class RepeatTask:
    """One repeat of one grid cell: P of the pool, R reaches, repeat k."""

    participants: int
    reaches: int
    repeat: int
    seed: int
    pool: tuple[dict[str, Any], ...]


def power_repeat(task: RepeatTask) -> dict[str, dict[str, bool]]:
    """Simulate one repeat; return finding -> {'wilcoxon': detected, 't': detected}."""
    rng = np.random.default_rng([task.seed, task.participants, task.reaches, task.repeat])
    chosen = rng.choice(len(task.pool), size=task.participants, replace=False)
    table = {}
    for position, member in enumerate(chosen):
        entry = task.pool[member]
        model = solve_human(subject_from_dict(entry['true_subject']).subject)
        gains = {name: gains_from_dict(values) for name, values in entry['gains'].items()}
        # A fresh participant index per repeat and position: new sampling, same models.
        key = ((task.participants * 10**6 + task.reaches) * 10**6 + task.repeat) * 10**3
        rngs = streams(task.seed + 1, key + position)
        human = simulate_block(model, None, task.reaches, rngs['human'])
        participant = pseudonym(int(entry['index']))
        _, metrics, scores, _ = run_blocks(participant, model, gains, human, task.reaches, rngs)
        table[participant] = {c: {**metrics[c], **scores.get(c, {})} for c in metrics}
    stats = group_statistics(table, FINDINGS + scale_comparisons(), rng, resamples=0)
    return {key: {'wilcoxon': f['detected_wilcoxon'], 't': f['detected_t']}
            for key, f in stats['findings'].items()}


def proportion_ci(hits: int, total: int) -> tuple[float, float]:
    """Return the 95 % Clopper-Pearson interval of hits / total."""
    interval = scipy.stats.binomtest(hits, total).proportion_ci(0.95, method='exact')
    return float(interval.low), float(interval.high)


def power_table(spec: PowerSpec, detections: dict[tuple[int, int], list[dict]]) -> list[dict]:
    """Return one row per (P, R, finding, test) with power and its interval."""
    rows = []
    for (participants, reaches), repeats in sorted(detections.items()):
        for finding in repeats[0]:
            for test in ('wilcoxon', 't'):
                hits = sum(repeat[finding][test] for repeat in repeats)
                low, high = proportion_ci(hits, len(repeats))
                rows.append({'participants': participants, 'reaches': reaches,
                             'finding': finding, 'test': test, 'power': hits / len(repeats),
                             'ci': [low, high], 'repeats': len(repeats)})
    return rows


def run_power(spec: PowerSpec, client: Any, say: Callable[[str], None] = print) -> list[dict]:
    """Run the pools and the repeats on ``client``; write power.json and power.png."""
    for count in spec.participants:
        check_participants(count)
    if spec.repeats < 1:
        raise CohortError(f'--repeats {spec.repeats}: at least 1')
    loaded = load_population(spec.population)
    settings = load_hvroc_variants(config_file('hvroc.yaml'), ASSISTED, loaded.synthesis)
    size = max(spec.participants)
    pool_tasks = [ParticipantTask(index, spec.seed, loaded.population, reaches, reaches,
                                  settings, loaded.identification)
                  for reaches in spec.reaches for index in range(1, size + 1)]
    results: list[Any] = [None] * len(pool_tasks)
    say(f'pool: {size} virtual participants for each of {len(spec.reaches)} reach counts')
    run_tasks(client, run_participant, pool_tasks,
              lambda index, result: results.__setitem__(index, result), say,
              label=lambda task: f'{task.participant} ({task.reaches} reaches)')
    pools = {reaches: tuple(
        {k: r[k] for k in ('index', 'true_subject', 'gains', 'seconds')}
        for r, t in zip(results, pool_tasks, strict=True) if t.reaches == reaches)
        for reaches in spec.reaches}
    repeat_tasks = [RepeatTask(p, r, k, spec.seed, pools[r]) for p in spec.participants
                    for r in spec.reaches for k in range(spec.repeats)]
    outcomes: list[Any] = [None] * len(repeat_tasks)
    say(f'repeats: {len(repeat_tasks)} simulated studies')
    run_tasks(client, power_repeat, repeat_tasks,
              lambda index, result: outcomes.__setitem__(index, result),
              _quiet_every(say, max(1, len(repeat_tasks) // 20)),
              label=lambda task: f'P={task.participants} R={task.reaches}')
    detections: dict[tuple[int, int], list[dict]] = {}
    for task, outcome in zip(repeat_tasks, outcomes, strict=True):
        detections.setdefault((task.participants, task.reaches), []).append(outcome)
    rows = power_table(spec, detections)
    private_dir(spec.out)
    seconds = [entry['seconds'] for pool in pools.values() for entry in pool]
    write_json(spec.out / 'power.json', {
        'alpha': ALPHA, 'repeats': spec.repeats, 'pool_size': size, 'rows': rows,
        'seconds_per_pool_participant': float(np.mean(seconds)),
    }, indent=2)
    plot_power(spec.out / 'power.png', rows)
    return rows


def _quiet_every(say: Callable[[str], None], every: int) -> Callable[[str], None]:
    """Return a progress printer that passes every ``every``-th line (and the last)."""
    count = {'n': 0}

    def printer(line: str) -> None:
        count['n'] += 1
        done, _, total = line.split('] ', 1)[1].partition(' ')[0].partition('/')
        if count['n'] % every == 0 or done == total:
            say(line)

    return printer


def format_power_table(rows: Sequence[dict], test: str = 'wilcoxon') -> str:
    """Return a Markdown table: one row per (P, R), one column per finding, power [CI]."""
    cells: dict[tuple[int, int], dict[str, str]] = {}
    for row in rows:
        if row['test'] == test:
            low, high = row['ci']
            cells.setdefault((row['participants'], row['reaches']), {})[row['finding']] = (
                f'{row["power"]:.2f} [{low:.2f}, {high:.2f}]')
    findings = sorted({row['finding'] for row in rows})
    lines = ['| participants | reaches | ' + ' | '.join(findings) + ' |',
             '|---|---|' + '---|' * len(findings)]
    for (participants, reaches), by in sorted(cells.items()):
        lines.append(f'| {participants} | {reaches} | '
                     + ' | '.join(by.get(f, '') for f in findings) + ' |')
    return '\n'.join(lines)
