"""The virtual cohort on Dask, the dataset files, group statistics with and without an effect."""

import csv
import json
import os
import re
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.stats
import yaml
from mcap_ros2.reader import read_ros2_messages

from hvroc_ros.cli import main
from hvroc_ros.cohort.cluster import dask_client
from hvroc_ros.cohort.cohort import CohortSpec, run_cohort
from hvroc_ros.cohort.participant import run_blocks, simulate_block, streams
from hvroc_ros.core.automation import AutomationGains
from hvroc_ros.core.group_stats import FINDINGS, group_statistics, scale_comparisons
from hvroc_ros.core.human import solve_human
from hvroc_ros.core.hvroc import synthesize
from hvroc_ros.core.population import Population, draw_subject
from hvroc_ros.io.dataset_files import PARTICIPANT_COLUMNS
from hvroc_ros.io.hvroc_config import load_hvroc_settings
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.population_file import load_population
from hvroc_ros.io.subject_file import load_subject, subject_to_dict

REPO = Path(__file__).resolve().parents[2]
SPREAD = ("{'Q_N[v]': 0.3, 'Q_N[f]': 0.3, R: 0.3, sigma_1: 0.25, sigma_2: 0.25, sigma_3: 0.25, "
          'sigma_4: 0.25, sigma_5: 0.25, sigma_6: 0.25, sigma_7: 0.25, sigma_8: 0.2, '
          'sigma_9: 0.2}')
# The cheapest identification and synthesis that still run every step (tests must be fast).
TINY = ('procedure:\n  identification: {max_outer: 1, global_points: 2, local_iterations: 1}\n'
        '  synthesis: {popsize: 3, maxiter: 5}\n')


def population_file(folder: Path, spread: str = SPREAD) -> Path:
    path = folder / 'population.yaml'
    path.write_text(f'median: {config_file("subject_paper.yaml")}\nspread: {spread}\n{TINY}')
    return path


def drawn_subject(population: Path, seed: int, index: int) -> dict:
    """The true subject of a cohort's ``index``-th participant, drawn here from its stream."""
    drawn = draw_subject(load_population(population).population,
                         streams(seed, index)['population'])
    return json.loads(json.dumps(subject_to_dict(drawn)))


def numbers(root: Path) -> dict:
    """Everything numeric of a cohort (not the answers' timestamps)."""
    result = {}
    for path in sorted(root.glob('sub-*/model/virtual_participant.json')):
        document = json.loads(path.read_text())
        result[document['participant']] = {k: document[k] for k in (
            'metrics', 'scores', 'effects', 'true_subject', 'identified_subject', 'gains')}
    return result


@pytest.fixture(scope='module')
def local_cohort(tmp_path_factory):
    folder = tmp_path_factory.mktemp('cohort')
    spec = CohortSpec(4, population_file(folder), folder / 'local', reaches=40, seed=5,
                      blocks='sampled')
    lines = []
    with dask_client(workers=2) as client:
        stats = run_cohort(spec, client, lines.append)
    return spec, stats, lines


@pytest.mark.slow
def test_a_four_participant_cohort_runs_through_a_local_cluster(local_cohort):
    spec, stats, lines = local_cohort
    root = spec.out
    assert sum('done' in line for line in lines) == 4
    # Each participant's own time, as the lab plans a cohort by it.
    assert sum(bool(re.search(r' done in \d+\.\d s \(', line)) for line in lines) == 4, lines
    result = numbers(root)
    assert sorted(result) == ['P01', 'P02', 'P03', 'P04']
    for index, (participant, entry) in enumerate(sorted(result.items()), start=1):
        # Sampled or recorded, a participant is the one the cohort seed and index draw.
        assert entry['true_subject'] == drawn_subject(spec.population, spec.seed, index)
        assert set(entry['metrics']) == {'human', 'high', 'low'}
        assert entry['metrics']['human']['n_trials'] == 40
        for effect in entry['effects'].values():
            low, high = effect['recorded_ci']
            assert low <= effect['recorded'] <= high
            assert effect['sampling_error'] == pytest.approx(effect['recorded']
                                                             - effect['predicted_true'])
        assert (root / f'sub-{participant}/report/sub-{participant}_report.html').is_file()
    assert stats['participants'] == ['P01', 'P02', 'P03', 'P04']
    assert (root / 'group' / 'group_report.html').read_text().count('data:image/png') >= 8
    # Resume: nothing left to do, the same numbers.
    again = []
    with dask_client(workers=1) as client:
        run_cohort(spec, client, again.append)
    assert any('4 of 4 participants done' in line for line in again)
    assert numbers(root) == result


@pytest.mark.slow
def test_dataset_files_validate_with_the_right_columns(local_cohort):
    root = local_cohort[0].out
    description = json.loads((root / 'dataset_description.json').read_text())
    assert {'Name', 'BIDSVersion', 'DatasetType'} <= set(description)
    sidecar = json.loads((root / 'participants.json').read_text())
    with open(root / 'participants.tsv', newline='') as stream:
        rows = list(csv.DictReader(stream, delimiter='\t'))
    assert tuple(rows[0]) == PARTICIPANT_COLUMNS and set(sidecar) == set(PARTICIPANT_COLUMNS)
    assert [row['participant_id'] for row in rows] == [f'sub-P0{i}' for i in range(1, 5)]
    assert [row['order'] for row in rows] == ['high-low', 'low-high'] * 2
    assert {row['completed'] for row in rows} == {row['simulated'] for row in rows} == {'true'}
    assert (root / 'README').read_text().startswith('HVROC')
    assert oct((root / 'participants.tsv').stat().st_mode & 0o777) == '0o600'


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


@pytest.mark.slow
def test_the_same_participants_through_a_dask_scheduler_and_worker_are_identical(local_cohort,
                                                                                tmp_path):
    # Each participant's draws come from the cohort seed and its index alone, so the first two
    # of a two-participant cohort are the local cohort's first two.
    spec = local_cohort[0]
    port = _free_port()
    env = dict(os.environ, PYTHONPATH=str(REPO))
    binary = Path(sys.executable).parent
    scheduler = subprocess.Popen([str(binary / 'dask'), 'scheduler', '--host', '127.0.0.1',
                                  '--port', str(port), '--no-dashboard'], env=env,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = subprocess.Popen([str(binary / 'dask'), 'worker', f'tcp://127.0.0.1:{port}',
                               '--nthreads', '1', '--nworkers', '1', '--no-dashboard'], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        out = tmp_path / 'remote'
        code = main(['cohort', '--participants', '2', '--population', str(spec.population),
                     '--reaches', '40', '--seed', '5', '--out', str(out), '--blocks', 'sampled',
                     '--scheduler',
                     f'tcp://127.0.0.1:{port}', '--connect-timeout', '30'])
        assert code == 0
        local = numbers(spec.out)
        assert numbers(out) == {participant: local[participant] for participant in ('P01', 'P02')}
    finally:
        for process in (worker, scheduler):
            process.terminate()
            process.wait(timeout=30)


@pytest.mark.slow
def test_recorded_blocks_make_a_study_root_of_real_sessions(tmp_path):
    """Each virtual participant runs the study itself: bags of the node graph, its true model."""
    population = population_file(tmp_path)
    spec = CohortSpec(2, population, tmp_path / 'recorded', reaches=10, assisted_reaches=5,
                      seed=5)
    lines = []
    with dask_client(workers=2) as client:
        stats = run_cohort(spec, client, lines.append)
    assert stats['participants'] == ['P01', 'P02']
    tiny = yaml.safe_load(TINY)['procedure']
    for index, participant in ((1, 'P01'), (2, 'P02')):
        root = spec.out / f'sub-{participant}'
        done = json.loads((root / 'model' / 'virtual_participant.json').read_text())
        # The participant the cohort seed and index draw, as a sampled cohort draws it too.
        assert done['true_subject'] == drawn_subject(population, spec.seed, index)
        study = json.loads((root / 'study.json').read_text())
        assert all(step['done'] for step in study['steps'].values())
        settings = study['settings']
        assert settings['subject'] == str(root / 'model' / 'subject_true.yaml')
        assert settings['transport'] == 'inprocess'
        assert {k: settings['identification'][k] for k in tiny['identification']} == \
            tiny['identification']
        assert settings['synthesis'] == tiny['synthesis']
        # Every block is a bag of the graph, read here by mcap_ros2: the human-only block has
        # the 10 analysed reaches (the sequence alternates, so 20 trials), each assisted one 5.
        for name, reaches in (('human_block', 10), ('block_1', 5), ('block_2', 5)):
            bag = Path(study['steps'][name]['bag'])
            (mcap,) = bag.glob('*.mcap')
            starts, states = 0, 0
            for message in read_ros2_messages(str(mcap)):
                if message.channel.topic == '/hvroc/task/events':
                    event = json.loads(message.ros_msg.data)
                    starts += event['phase'] == 'announce' and event['start'] < 0 < event['target']
                states += message.channel.topic == '/hvroc/state'
            assert starts == reaches and states > 2 * reaches * 100, (name, starts, states)
        # The recorded effect is the analysis's own peak-variance ratio of the blocks.
        analysis = json.loads((root / 'report' / 'metrics.json').read_text())['conditions']
        peak = {c: next(iter(by.values()))['peak_var_p'] for c, by in analysis.items()}
        for condition, effect in done['effects'].items():
            assert effect['recorded'] == pytest.approx(peak[condition] / peak['human'])
    table = (spec.out / 'participants.tsv').read_text().splitlines()
    assert [line.split('\t')[0] for line in table[1:]] == ['sub-P01', 'sub-P02']
    assert (spec.out / 'group' / 'group_report.html').is_file()


def test_group_finds_a_known_effect_and_no_more_than_alpha_without_one():
    subject = load_subject(config_file('subject_paper.yaml')).subject
    population = Population(subject, np.full(12, 0.1))
    settings = load_hvroc_settings(config_file('hvroc.yaml'), 'low', {'popsize': 3,
                                                                      'maxiter': 5})
    median = solve_human(subject)
    low = synthesize(median, settings).gains
    zero = AutomationGains(np.zeros_like(low.L_A), low.K_A, low.L_H)

    def cohort(gains: dict, seed: int, n: int, reaches: int, family=None, spread=True) -> dict:
        table = {}
        for index in range(1, n + 1):
            rngs = streams(seed, index)
            model = solve_human(draw_subject(population, rngs['population'])) if spread else median
            human = simulate_block(model, None, reaches, rngs['human'])
            _, metrics, scores, _ = run_blocks(f'P{index:02d}', model, gains, human, reaches,
                                               rngs)
            table[f'P{index:02d}'] = {c: {**metrics[c], **scores.get(c, {})} for c in metrics}
        return group_statistics(table, family or FINDINGS + scale_comparisons(),
                                np.random.default_rng(seed), resamples=0)

    # Known effect: both conditions get the "low" gains (peak variance 0.58 of human-only).
    known = cohort({'high': low, 'low': low}, 1, 10, 60)
    tests = {test['key']: test for test in known['tests']}
    for key in ('F1 peak_var_p high<human', 'F1 peak_var_p low<human'):
        assert tests[key]['significant_wilcoxon'] and tests[key]['significant_t'], tests[key]
    assert known['findings']['F1']['detected_wilcoxon']
    # No effect: gains that do nothing; over 20 repeats no more significant than alpha allows.
    hits = {'wilcoxon': 0, 't': 0}
    for repeat in range(20):
        stats = cohort({'high': zero, 'low': zero}, 100 + repeat, 8, 20, family=FINDINGS[:1],
                       spread=False)
        for kind in hits:
            hits[kind] += stats['tests'][0][f'{kind}_p'] < 0.05
    # Binomial(20, 0.05): P(X >= 4) = 0.016.
    assert max(hits.values()) <= 3, hits


@pytest.mark.parametrize(('words', 'named'), [
    (['--participants', '1'], 'at least 2'),
    (['--participants', '0'], 'at least 2'),
    (['--population', '{negative}'], 'spread.sigma_1'),
    (['--population', '{missing}'], 'missing R'),
    (['--blocks', 'bogus'], 'argument --blocks: invalid choice'),
    (['--scheduler', 'tcp://127.0.0.1:{port}', '--connect-timeout', '2'],
     'tcp://127.0.0.1:{port}'),
])
def test_bad_cohort_input_is_one_line_and_writes_nothing(tmp_path, capsys, words, named):
    port = _free_port()
    negative = population_file(tmp_path, SPREAD.replace('sigma_1: 0.25', 'sigma_1: -0.1'))
    negative = negative.rename(tmp_path / 'negative.yaml')
    missing = population_file(tmp_path, SPREAD.replace(' R: 0.3,', ''))
    missing = missing.rename(tmp_path / 'missing.yaml')
    words = [w.format(negative=negative, missing=missing, port=port) for w in words]
    base = ['cohort', '--participants', '4', '--population', str(missing), '--out',
            str(tmp_path / 'out')]
    if '--population' in words:
        base = base[:3] + base[5:]
    if '--participants' in words:
        base = ['cohort', '--population', str(population_file(tmp_path)), '--out',
                str(tmp_path / 'out')]
    if '--scheduler' in words:
        base = ['cohort', '--participants', '2', '--population', str(population_file(tmp_path)),
                '--out', str(tmp_path / 'out')]
    try:
        code = main(base + words)
    except SystemExit as exit_:  # argparse's own refusals (an unknown choice)
        code = exit_.code
    err = capsys.readouterr().err.splitlines()
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith('hvroc cohort: error: ') and named.format(port=port) in err[0]
    assert not (tmp_path / 'out').exists()


def test_group_refuses_a_root_without_completed_participants(tmp_path, capsys):
    (tmp_path / 'root' / 'sub-P01').mkdir(parents=True)
    code = main(['group', str(tmp_path / 'root'), '--out', str(tmp_path / 'g')])
    err = capsys.readouterr().err.splitlines()
    assert code == 2 and len(err) == 1 and 'at least 2' in err[0], err
    assert not (tmp_path / 'g').exists()
    assert sorted(p.name for p in (tmp_path / 'root').iterdir()) == ['sub-P01']


@pytest.mark.slow
def test_power_over_a_tiny_grid_through_the_command_line(tmp_path):
    out = tmp_path / 'power'
    code = main(['power', '--population', str(population_file(tmp_path)), '--participants',
                 '2,3', '--reaches', '20', '--repeats', '3', '--seed', '1', '--workers', '1',
                 '--out', str(out)])
    assert code == 0
    document = json.loads((out / 'power.json').read_text())
    assert document['repeats'] == 3 and document['pool_size'] == 3
    rows = document['rows']
    cells = {(row['participants'], row['reaches'], row['finding'], row['test']) for row in rows}
    assert {(p, r, f) for p, r, f, _ in cells} == {
        (p, 20, f) for p in (2, 3) for f in ('F1', 'F2', 'F3', 'F4')}
    for row in rows:
        detected = round(row['power'] * 3)
        assert row['power'] == pytest.approx(detected / 3)
        # Clopper-Pearson 95 % from the beta quantiles, computed here.
        low = 0.0 if detected == 0 else scipy.stats.beta.ppf(0.025, detected, 4 - detected)
        high = 1.0 if detected == 3 else scipy.stats.beta.ppf(0.975, detected + 1, 3 - detected)
        assert row['ci'] == pytest.approx([low, high])
    assert (out / 'power.png').read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
