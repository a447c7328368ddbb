"""Every bad input ends in one line before any work: a table over the subcommands.

Each case runs ``hvroc_ros.cli`` as ``python -m hvroc_ros.cli`` would, in a process of its own,
with its own copy of the inputs, and must end with exit code 2, exactly one stderr line
``hvroc <command>: error: ...`` that names the file, key or option, and no file created or
changed in its folder. To stay fast on two cores the processes are forked from a few drivers
that import the package once (test/cli_fork.py); the output path cases of
test/test_cli_outputs.py are not repeated here.
"""

import json
import os
import shutil
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from test.cli_fork import start_driver

REPO = Path(__file__).resolve().parents[1]
DRIVERS = 4


@dataclass(frozen=True)
class Case:
    """One bad input: the words after ``hvroc`` and what the one line must name.

    ``{d}`` in ``argv`` and ``names`` is the case's folder, which holds a copy of the inputs.
    """

    id: str
    argv: tuple[str, ...]
    names: str

    @property
    def command(self) -> str:
        return self.argv[0]


# -- the inputs: one good file of each kind and its malformed variants ---------------------------

PAPER_YAML = (REPO / 'config' / 'subject_paper.yaml').read_text()
PAPER = yaml.safe_load(PAPER_YAML)
HVROC = yaml.safe_load((REPO / 'config' / 'hvroc.yaml').read_text())


def _changed(document: dict, dotted: str, value: object) -> dict:
    """Return a deep copy of ``document`` with key ``a.b`` set to ``value`` (``...`` deletes)."""
    copy = json.loads(json.dumps(document))
    *parents, last = dotted.split('.')
    node = copy
    for key in parents:
        node = node[key]
    if value is ...:
        del node[last]
    else:
        node[last] = value
    return copy


# name -> (file content, the key or word the line must name besides the file)
SUBJECTS: dict[str, tuple[bytes, str]] = {
    'not UTF-8': (PAPER_YAML.encode() + b'# \xff\xfe\n', 'not UTF-8'),
    'Latin-1 comment': (PAPER_YAML.replace('section', 'sectión').encode('latin-1'), 'not UTF-8'),
    'empty': (b'', 'must be a mapping'),
    'a list': (b'- 1\n- 2\n', 'must be a mapping'),
    'a scalar': (b'42\n', 'must be a mapping'),
    'malformed YAML': (b'dt: [0.01\nhorizon: 100\n', 'malformed YAML'),
    'a python tag': (b'dt: !!python/object:os.system x\n', 'malformed YAML'),
    'dt missing': (yaml.safe_dump(_changed(PAPER, 'dt', ...)).encode(), 'dt'),
    'dt negative': (yaml.safe_dump(_changed(PAPER, 'dt', -0.01)).encode(), 'dt'),
    'horizon a word': (yaml.safe_dump(_changed(PAPER, 'horizon', 'long')).encode(), 'horizon'),
    'horizon huge': (yaml.safe_dump(_changed(PAPER, 'horizon', 50_000_000)).encode(), 'horizon'),
    'horizon 1': (yaml.safe_dump(_changed(PAPER, 'horizon', 1)).encode(), 'horizon'),
    'horizon true': (yaml.safe_dump(_changed(PAPER, 'horizon', True)).encode(), 'horizon'),
    'plant a list': (yaml.safe_dump(_changed(PAPER, 'plant', [50.0])).encode(), 'plant'),
    'mass a mapping': (yaml.safe_dump(_changed(PAPER, 'plant.mass', {'kg': 5})).encode(),
                       'plant.mass'),
    'cost a list': (yaml.safe_dump(_changed(PAPER, 'cost', [1, 2])).encode(), 'cost'),
    'R missing': (yaml.safe_dump(_changed(PAPER, 'cost.R', ...)).encode(), 'cost.R'),
    'R a list': (yaml.safe_dump(_changed(PAPER, 'cost.R', [1e-9])).encode(), 'cost.R'),
    'Q_N short': (yaml.safe_dump(_changed(PAPER, 'cost.Q_N', [1.0, 2.0])).encode(), 'cost.Q_N'),
    'Q_N nested': (yaml.safe_dump(_changed(PAPER, 'cost.Q_N', [[1.0]] * 5)).encode(),
                   'cost.Q_N[0]'),
    'Q_N infinite': (PAPER_YAML.replace('Q_N: [1.0,', 'Q_N: [.inf,').encode(), 'cost.Q_N[0]'),
    'sigma a word': (yaml.safe_dump(_changed(PAPER, 'noise.sigma', 'small')).encode(),
                     'noise.sigma'),
    'sigma negative': (PAPER_YAML.replace('sigma: [1.8e-3', 'sigma: [-1.8e-3').encode(),
                       'noise.sigma[0]'),
    'noise missing': (yaml.safe_dump(_changed(PAPER, 'noise', ...)).encode(), 'noise'),
    'reach a word': (yaml.safe_dump(_changed(PAPER, 'reach', 'far')).encode(), 'reach'),
}

SETTINGS: dict[str, tuple[bytes, str]] = {
    'not UTF-8': (b'common:\n  seed: 1 # \xff\n', 'not UTF-8'),
    'a list': (b'- high\n', 'must be a mapping'),
    'common a list': (yaml.safe_dump(_changed(HVROC, 'common', [1])).encode(), 'common'),
    'variant missing': (yaml.safe_dump(_changed(HVROC, 'high', ...)).encode(), 'high'),
    'unknown key': (yaml.safe_dump(_changed(HVROC, 'high.speed', 2)).encode(), 'speed'),
    'popsize a word': (yaml.safe_dump(_changed(HVROC, 'common.popsize', 'ten')).encode(),
                       'popsize'),
    'maxiter 0': (yaml.safe_dump(_changed(HVROC, 'common.maxiter', 0)).encode(), 'maxiter'),
    'seed negative': (yaml.safe_dump(_changed(HVROC, 'common.seed', -1)).encode(), 'seed'),
    'seed huge': (yaml.safe_dump(_changed(HVROC, 'common.seed', 2**40)).encode(), 'seed'),
    'workers a float': (yaml.safe_dump(_changed(HVROC, 'common.workers', 1.5)).encode(),
                        'workers'),
    'aware a word': (yaml.safe_dump(_changed(HVROC, 'common.aware', 'yes please')).encode(),
                     'aware'),
    's short': (yaml.safe_dump(_changed(HVROC, 'high.s', [1.0])).encode(), 's'),
    'rho_end a word': (yaml.safe_dump(_changed(HVROC, 'common.rho_end', 'one')).encode(),
                       'rho_end'),
    'tol 0': (yaml.safe_dump(_changed(HVROC, 'common.tol', 0.0)).encode(), 'tol'),
}


def _gains_archive(path: Path, metadata: object, **arrays: np.ndarray) -> None:
    shapes = {'L_A': (99, 1, 5), 'K_A': (99, 5, 2), 'L_H': (99, 1, 5)}
    stored = {name: np.zeros(shape) for name, shape in shapes.items()} | arrays
    np.savez(path, metadata=np.array(json.dumps(metadata)), **stored)


def write_inputs(root: Path) -> None:
    """Write every input of the table into ``root``."""
    from hvroc_ros.core.automation import AutomationGains
    from hvroc_ros.io.gains_file import save_gains
    from hvroc_ros.io.session_layout import open_session
    from hvroc_ros.io.subject_file import load_subject, subject_hash
    from test.replay.bags import write_session_bag

    subjects, settings, gains = root / 'subjects', root / 'settings', root / 'gains'
    for folder in (subjects, settings, gains):
        folder.mkdir()
    for index, (content, _) in enumerate(SUBJECTS.values()):
        (subjects / f'{index}.yaml').write_bytes(content)
    for index, (content, _) in enumerate(SETTINGS.values()):
        (settings / f'{index}.yaml').write_bytes(content)
    (root / 'a_folder.yaml').mkdir()
    (root / 'a_folder.npz').mkdir()
    paper = load_subject(REPO / 'config' / 'subject_paper.yaml').subject
    good = gains / 'good.npz'
    save_gains(good, AutomationGains(*(np.zeros(s) for s in GOOD_SHAPES)), paper)
    data = good.read_bytes()
    header = {'dt': 0.01, 'horizon': 100, 'subject_hash': subject_hash(paper)}
    (gains / 'empty.npz').write_bytes(b'')
    (gains / 'truncated.npz').write_bytes(data[: len(data) // 2])
    (gains / 'tail cut.npz').write_bytes(data[:-8])
    (gains / 'text.npz').write_text('L_A = 1\n')
    np.save(gains / 'one array.npy', np.zeros(3))
    _gains_archive(gains / 'metadata list.npz', [1, 2])
    _gains_archive(gains / 'metadata number.npz', 3)
    np.savez(gains / 'metadata not JSON.npz', metadata=np.array('{dt'),
             **{k: np.zeros(s) for k, s in zip(('L_A', 'K_A', 'L_H'), GOOD_SHAPES, strict=True)})
    _gains_archive(gains / 'hash missing.npz', {'dt': 0.01, 'horizon': 100})
    _gains_archive(gains / 'horizon a word.npz', {**header, 'horizon': '100'})
    _gains_archive(gains / 'NaN gains.npz', header, L_A=np.full((99, 1, 5), np.nan))
    _gains_archive(gains / 'wrong shape.npz', header, K_A=np.zeros((98, 5, 2)))
    _gains_archive(gains / 'text gains.npz', header, L_H=np.array(['a', 'b']))
    np.savez(gains / 'no arrays.npz', metadata=np.array(json.dumps(header)))
    other = replace(paper, horizon=50)
    save_gains(gains / 'other subject.npz',
               AutomationGains(*(np.zeros((49, *s[1:])) for s in GOOD_SHAPES)), other)
    write_session_bag(root / 'bag')  # a readable bag without task trials
    shutil.copytree(root / 'bag', root / 'bag_copy')
    write_ideal_chain_bag(root / 'iiwa_bag')
    (root / 'subject_dt.yaml').write_text(PAPER_YAML.replace('dt: 0.01 ', 'dt: 0.02 '))
    (root / 'torn').mkdir()  # a recorder killed after 100 bytes: header, no complete message
    (root / 'torn' / 'torn_0.mcap').write_bytes((root / 'bag' / 'bag_0.mcap').read_bytes()[:100])
    (root / 'not_a_bag').mkdir()
    (root / 'a_file').write_text('x')
    (root / 'model.png').mkdir()  # the default figure of identify --out model.yaml
    (root / 'drivers.yaml').write_text(DRIVER_PROFILES)
    open_session(root / 'piloted', 'P07', 1, condition='human', order='human',
                 extra={'pilot': True})  # a participant who has a pilot session


def write_ideal_chain_bag(path: Path) -> None:
    """A session through the simulated iiwa (no robot driver): two human-only reaches.

    Both ends of the force path are recorded (applied at the flange, published to the mass) and
    the arm's joint states are the sim's ``/iiwa/joint_states``; dt 0.01 s, N = 100.
    """
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from hvroc_ros.contract import encode_event
    from hvroc_ros.io.bag import BagWriter
    from hvroc_ros.trial.events import Trial

    t0, dt_ns, samples = 1_700_000_000_000_000_000, 10_000_000, 100
    trials = [Trial(i, start, -start, 'human', i * samples, t0 + i * samples * dt_ns, samples,
                    0.01, analysed=start < 0) for i, start in enumerate((-0.12, 0.12))]
    topics = {'/hvroc/state': 'sensor_msgs/msg/JointState',
              '/iiwa/joint_states': 'sensor_msgs/msg/JointState',
              '/iiwa/ee_wrench_applied': 'geometry_msgs/msg/WrenchStamped',
              '/hvroc/human/wrench': 'geometry_msgs/msg/WrenchStamped',
              '/hvroc/task/events': 'std_msgs/msg/String'}
    with BagWriter(path, fsync=False, custom_data={'participant': 'P01'}) as bag:
        for topic, msgtype in topics.items():
            bag.add_connection(topic, msgtype)
        for trial in trials:
            text = encode_event('announce', trial.fields())
            bag.write('/hvroc/task/events', trial.due_ns - 1, serialize_message(String(data=text)))
            for t in range(samples):
                stamp = trial.due_ns + t * dt_ns
                p = trial.start + trial.reach * t / (samples - 1)
                state = JointState(name=['x'], position=[p], velocity=[0.0], effort=[1.0])
                state.header.stamp.sec, state.header.stamp.nanosec = divmod(stamp, 10**9)
                arm = JointState(name=[f'j{j}' for j in range(7)], position=[0.0] * 7)
                force = WrenchStamped()
                force.header.stamp = state.header.stamp
                force.wrench.force.x = 1.0 + 0.01 * t
                bag.write('/hvroc/state', stamp, serialize_message(state))
                bag.write('/iiwa/joint_states', stamp + 1, serialize_message(arm))
                for topic in ('/iiwa/ee_wrench_applied', '/hvroc/human/wrench'):
                    bag.write(topic, stamp + 2, serialize_message(force))


DRIVER_PROFILES = '''
no_input:
  joint_states_topic: /joint_states
  joint_names: [j1, j2, j3, j4, j5, j6, j7]
  input: joint_torques
  command_topic: /forward_position_controller/commands
  period: 0.005
tool_frame:
  joint_states_topic: /lbr/joint_states
  joint_names: [j1, j2, j3, j4, j5, j6, j7]
  input: wrench
  input_topic: /lbr/force_torque_broadcaster/wrench
  wrench_frame: tool0
  command_topic: /lbr/forward_position_controller/commands
  period: 0.01
'''
GOOD_SHAPES = ((99, 1, 5), (99, 5, 2), (99, 1, 5))
GAINS = {
    'empty.npz': 'No data left',
    'truncated.npz': 'not a readable gains file',
    'tail cut.npz': 'not a readable gains file',
    'text.npz': 'not a readable gains file',
    'one array.npy': 'a single array',
    'metadata list.npz': 'metadata',
    'metadata number.npz': 'metadata',
    'metadata not JSON.npz': 'metadata',
    'hash missing.npz': 'metadata.subject_hash',
    'horizon a word.npz': 'metadata.horizon',
    'NaN gains.npz': 'L_A',
    'wrong shape.npz': 'K_A',
    'text gains.npz': 'L_H',
    'no arrays.npz': 'L_A',
    'other subject.npz': 'another subject',
}

# -- the table ------------------------------------------------------------------------------------

SESSION = ('session', '--participant', 'P01', '--sim-human', '--out', '{d}/data')
STUDY = ('study', '--participant', 'P01', '--sim-human', '--out', '{d}/data')
SYNTH = ('synthesize', '--subject', str(REPO / 'config' / 'subject_paper.yaml'),
         '--variability', 'high', '--out', '{d}/gains.npz')
REPLAY = ('replay', '{d}/bag')
POWER = ('--out', '{d}/power')
COHORT = ('--participants', '4', '--out', '{d}/cohort')


def cases() -> list[Case]:
    """Return the table: every kind of bad input against every command that reads it."""
    table = []

    def add(id_: str, names: str, *argv: str) -> None:
        table.append(Case(id_, argv, names))

    for index, (name, (_, key)) in enumerate(SUBJECTS.items()):
        path = f'{{d}}/subjects/{index}.yaml'
        # The line names the file and what is wrong with it (the key).
        for command, option in (('simulate', '--subject'), ('synthesize', '--subject'),
                                ('identify', '--start'), ('analyze', '--subject')):
            extra = {
                'synthesize': ('--variability', 'low', '--out', '{d}/g.npz'),
                'identify': ('{d}/bag', '--out', '{d}/s.yaml'),
                'analyze': ('{d}/bag', '--out', '{d}/analysis'),
            }.get(command, ())
            add(f'{command} {option} {name}', f'{path}|{key}', command, *extra, option, path)
        if index % 5 == 0:
            add(f'study --subject {name}', f'{path}|{key}', *STUDY, '--subject', path)
        if index % 8 == 0:
            add(f'session --subject {name}', f'{path}|{key}', *SESSION, '--condition', 'human',
                '--subject', path)
    for command in ('simulate --subject', 'simulate --gains', 'session --gains',
                    'synthesize --config'):
        name, option = command.split()
        others = {'session': (*SESSION[1:], '--condition', 'high'),
                  'synthesize': SYNTH[1:]}.get(name, ())
        suffix = 'npz' if option == '--gains' else 'yaml'
        add(f'{command} a folder', option, name, *others, option, f'{{d}}/a_folder.{suffix}')
        add(f'{command} missing', 'no such file', name, *others, option, '{d}/absent')
    for file, key in GAINS.items():
        path = f'{{d}}/gains/{file}'
        add(f'simulate --gains {file}', f'{path}|{key}', 'simulate', '--gains', path)
        add(f'simulate --compare {file}', f'{path}|{key}', 'simulate', '--compare',
            '{d}/gains/good.npz', path)
        if file in ('empty.npz', 'metadata list.npz', 'other subject.npz'):
            add(f'session --gains {file}', f'{path}|{key}', *SESSION, '--condition', 'high',
                '--gains', path)
    for index, (name, (_, key)) in enumerate(SETTINGS.items()):
        path = f'{{d}}/settings/{index}.yaml'
        add(f'synthesize --config {name}', f'{path}|{key}', *SYNTH, '--config', path)
    numbers = [
        ('synthesize', '--seed', ['-1', str(2**40), '2147483648', 'one', '1.5'], SYNTH[1:]),
        ('synthesize', '--rho-end', ['nan', 'inf', 'half'], SYNTH[1:]),
        ('simulate', '--horizon', ['50000000', '100001', '1', '-5', 'abc', '1e3'], ()),
        ('identify', '--horizon', ['0', '1000000000'], ('{d}/bag', '--out', '{d}/s.yaml')),
        ('identify', '--transition', ['inf:0.12', '0.1:0.1', 'a:b', '-0.12'],
         ('{d}/bag', '--out', '{d}/s.yaml')),
        ('analyze', '--transition', ['nan:0.12', '0.12:0.12', '0.12'],
         ('{d}/bag', '--out', '{d}/a')),
        ('session', '--trials', ['100000000', '100001', '0', '-1', 'many'],
         (*SESSION[1:], '--condition', 'human')),
        ('session', '--seed', [str(2**31), '-3', str(2**40)],
         (*SESSION[1:], '--condition', 'human')),
        ('session', '--session', ['0', 'x'], (*SESSION[1:], '--condition', 'human')),
        ('study', '--trials', ['4', '1', '100000000', '0'], STUDY[1:]),
        ('study', '--assisted-trials', ['0', '100001'], STUDY[1:]),
        ('study', '--seed', ['2147483647', '2147483645', '-1'], STUDY[1:]),
        ('replay', '--rate', ['1e-300', '0', '-2', 'nan', '1e9', 'fast'], REPLAY[1:]),
        ('replay', '--clock', ['1e6', '-1', 'nan', 'inf'], REPLAY[1:]),
        ('replay', '--start-offset', ['-1', '1e300', 'nan', '5'], REPLAY[1:]),
        ('replay', '--delay', ['1e9', '-1', 'nan'], REPLAY[1:]),
        # Counts of a planned study: refused before a Dask cluster starts.
        ('power', '--repeats', ['1000000000', '10001', '0', 'many'], POWER),
        ('power', '--participants', ['100000000', '8,1001', '1', '8,8', '8,x'], POWER),
        ('power', '--reaches', ['1000000', '50,0', '150,150'], POWER),
        ('power', '--workers', ['100000000', '0'], POWER),
        ('cohort', '--participants', ['100000000', '1001', '1', 'x'], COHORT[2:]),
        ('cohort', '--reaches', ['100000000', '1001', '0'], COHORT),
        ('cohort', '--assisted-reaches', ['50001', '0'], COHORT),
        ('cohort', '--workers', ['100000000'], COHORT),
    ]
    words = {'--start-offset': 'start offset', '--rate': 'rate', '--clock': 'clock rate',
             '--delay': 'delay'}
    for command, option, values, others in numbers:
        for value in values:
            names = words.get(option, option)
            if command == 'study' and option in ('--trials', '--seed') and value in (
                    '4', '1', '2147483647', '2147483645'):
                names = option  # refused by the study's own check, which names the option
            add(f'{command} {option} {value}', names, command, *others, f'{option}={value}')
    ids = ['P07\n', 'P07\t', '', 'sub-P07', 'john', 'P 07', 'P07.x', 'P-07', 'anna19850312',
           'A' * 16 + '7', 'Pé07', 'p07@lab.org']
    for value in ids:
        add(f'session --participant {value!r}', '--participant', *SESSION[:1], '--participant',
            value, *SESSION[3:], '--condition', 'human')
    for value in ids[::3]:
        add(f'study --participant {value!r}', '--participant', 'study', '--participant', value,
            '--sim-human', '--out', '{d}/data')
    bags = [('missing', '{d}/no_bag', 'no_bag'), ('a file', '{d}/a_file', 'a_file'),
            ('not a bag', '{d}/not_a_bag', 'not_a_bag'),
            ('no trials', '{d}/bag', 'announce event')]
    for name, path, names in bags:
        add(f'identify bag {name}', names, 'identify', path, '--out', '{d}/s.yaml')
        add(f'analyze bag {name}', names, 'analyze', path, '--out', '{d}/analysis')
        if name != 'no trials':
            add(f'replay bag {name}', names, 'replay', path)
    add('replay --topics unknown', '/hvroc/nope', *REPLAY, '--topics', '/hvroc/nope')
    add('identify a real bag --out a folder', '--out', 'identify', '{d}/bag', '--out',
        '{d}/not_a_bag')
    add('identify default figure is a folder', 'model.png', 'identify', '{d}/bag', '--out',
        '{d}/model.yaml')
    add('synthesize a seed, --out a folder', '--out', *SYNTH[:-1], '{d}/not_a_bag', '--seed', '3')
    add('session high without gains', '--gains', *SESSION, '--condition', 'high')
    add('session human with gains', '--gains', *SESSION, '--condition', 'human', '--gains',
        '{d}/gains/good.npz')
    add('session condition bogus', '--condition', *SESSION, '--condition', 'medium')
    add('graph --no-robot --robot-driver', '--robot-driver', 'graph', '--no-robot',
        '--robot-driver', 'kuka_drivers')
    add('graph --sim-human --robot-driver', '--robot-driver', 'graph', '--sim-human',
        '--robot-driver', 'kuka_drivers')
    driver = (*SESSION, '--condition', 'human', '--realtime', '--emulate-driver')
    add('session --robot-driver unknown', "profile 'ur5'|kuka_drivers", *driver,
        '--robot-driver', 'ur5')
    add('session --robot-driver missing a topic', "'no_input'|missing input_topic", *driver,
        '--driver-profiles', '{d}/drivers.yaml', '--robot-driver', 'no_input')
    add('session --robot-driver frame not in the model', "'tool0' is not a frame", *driver,
        '--driver-profiles', '{d}/drivers.yaml', '--robot-driver', 'tool_frame')
    add('session --emulate-driver without --robot-driver', '--emulate-driver', *driver)
    add('session --emulate-driver lockstep', '--realtime', *SESSION, '--condition', 'human',
        '--robot-driver', 'kuka_drivers', '--emulate-driver')
    add('graph --robot-driver unknown', "profile 'ur5'", 'graph', '--robot-driver', 'ur5')
    add('parity a bag without an arm', '{d}/bag has no robot driver topics|without an arm',
        'parity', '{d}/bag', '--json', '{d}/parity.json')
    add('parity a bag through the simulated iiwa',
        '{d}/iiwa_bag has no robot driver topics|simulated iiwa', 'parity', '{d}/iiwa_bag',
        '--json', '{d}/parity.json', '--plot', '{d}/parity.png')
    # One bag counted twice: the same path, the same folder by another path, a copy.
    twice = ': its trials would count twice'
    add('analyze the same bag twice', f'{{d}}/bag is given twice{twice}', 'analyze', '{d}/bag',
        '{d}/bag/', '--out', '{d}/analysis')
    add('analyze one bag by two paths', f'are the same bag{twice}|{{d}}/not_a_bag/../bag',
        'analyze', '{d}/bag', '{d}/not_a_bag/../bag', '--out', '{d}/analysis')
    add('analyze a bag and its copy',
        f'{{d}}/bag and {{d}}/bag_copy are copies of one recording{twice}',
        'analyze', '{d}/iiwa_bag', '{d}/bag', '{d}/bag_copy', '--out', '{d}/analysis')
    add('analyze --subject of another dt', '{d}/subject_dt.yaml|dt 0.02 s|dt 0.01 s',
        'analyze', '{d}/iiwa_bag', '--subject', '{d}/subject_dt.yaml', '--out', '{d}/analysis')
    add('bag repair of 100 bytes', '{d}/torn: nothing recoverable|torn_0.mcap (100 bytes)',
        'bag', 'repair', '{d}/torn')
    add('parity not a bag', 'not_a_bag', 'parity', '{d}/not_a_bag', '--plot', '{d}/parity.png')
    add('study --robot-driver unknown', "profile 'ur5'", *STUDY, '--robot-driver', 'ur5',
        '--emulate-driver')
    add('study --emulate-driver without --robot-driver', '--emulate-driver', *STUDY,
        '--emulate-driver')
    add('graph --display bogus', '--display', 'graph', '--display', 'bogus')
    add('session --transport bogus', '--transport', *SESSION, '--condition', 'human',
        '--transport', 'bogus')
    add('session --transport inprocess --realtime', '--transport inprocess', *SESSION,
        '--condition', 'human', '--transport', 'inprocess', '--realtime')
    add('session --transport inprocess --display', '--transport inprocess', *SESSION,
        '--condition', 'human', '--transport', 'inprocess', '--display', 'headless')
    add('study --transport inprocess --display', '--transport inprocess', *STUDY,
        '--transport', 'inprocess', '--display', 'headless')
    add('study --transport inprocess without --sim-human', '--transport inprocess', 'study',
        '--participant', 'P07', '--out', '{d}/data', '--transport', 'inprocess')
    # A pilot: the table's drivers run without a screen (no DISPLAY) and, as on the CI
    # machine, without a gamepad.
    pilot = ('session', '--participant', 'P01', '--out', '{d}/data', '--condition', 'human')
    add('session --input with --sim-human', '--input|--sim-human', *pilot, '--sim-human',
        '--input', 'mouse')
    add('session --display windowed without a screen', '--display windowed|no display', *pilot,
        '--display', 'windowed')
    add('session --input mouse without a screen', '--display windowed|no display', *pilot,
        '--input', 'mouse')
    add('session --input gamepad without a gamepad', '--input gamepad|no gamepad', *pilot,
        '--input', 'gamepad')
    add('session --input bogus', '--input', *pilot, '--input', 'pen')
    add('session --input with --robot-driver', '--input|--robot-driver', *pilot,
        '--robot-driver', 'kuka_drivers', '--input', 'keyboard')
    add('session --input --display headless', '--input|--display windowed', *pilot,
        '--input', 'mouse', '--display', 'headless')
    add('study --input with --sim-human', '--input|--sim-human', *STUDY, '--input', 'mouse')
    add('study --input gamepad without a gamepad', '--input gamepad|no gamepad', *STUDY[:3],
        '--out', '{d}/data', '--input', 'gamepad')
    add('study of a piloted participant, not a pilot', 'P07|pilot|--allow-pilot-mix', 'study',
        '--participant', 'P07', '--sim-human', '--out', '{d}/piloted')
    return table


TABLE = cases()


# -- running: a few drivers fork one process per case (test/cli_fork.py) ----------------------


def _snapshot(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(root)): (p.lstat().st_size, p.lstat().st_mtime_ns)
            for p in root.rglob('*')}


@dataclass
class Result:
    code: int
    stdout: str
    stderr: str
    changed: list[str]


@pytest.fixture(scope='module')
def results(tmp_path_factory) -> dict[str, tuple[Case, Result, Path]]:
    """Run the whole table (a few drivers in parallel) and return each case's outcome."""
    base = tmp_path_factory.mktemp('bad_input')
    inputs, logs = base / 'inputs', base / 'logs'
    inputs.mkdir()
    logs.mkdir()
    write_inputs(inputs)
    folders, before, jobs = {}, {}, []
    for index, case in enumerate(TABLE):
        folder = base / f'case{index:03d}'
        shutil.copytree(inputs, folder)
        folders[case.id], before[case.id] = folder, _snapshot(folder)
        argv = [word.format(d=folder) for word in case.argv]
        jobs.append((argv, str(logs / f'{index}.out'), str(logs / f'{index}.err')))
    chunks = [jobs[i::DRIVERS] for i in range(DRIVERS)]
    env = dict(os.environ)
    for screen in ('DISPLAY', 'WAYLAND_DISPLAY'):  # the no-screen cases must find none
        env.pop(screen, None)

    def drive(chunk: list) -> list[list]:
        lines = ''.join(json.dumps([argv, str(REPO), out, err]) + '\n' for argv, out, err in chunk)
        driver = start_driver(env)
        answers, _ = driver.communicate(lines, timeout=300)
        assert driver.returncode == 0, driver.returncode
        return [json.loads(line) for line in answers.splitlines()]

    with ThreadPoolExecutor(DRIVERS) as pool:
        answers = list(pool.map(drive, chunks))
    answer = {case.id: answers[i % DRIVERS][i // DRIVERS] for i, case in enumerate(TABLE)}
    print('slowest cases:', sorted(((answer[c][1], c) for c in answer), reverse=True)[:15])
    outcome = {}
    for index, case in enumerate(TABLE):
        code = answer[case.id][0]
        folder = folders[case.id]
        after = _snapshot(folder)
        changed = sorted(k for k in after.keys() | before[case.id].keys()
                         if after.get(k) != before[case.id].get(k))
        result = Result(code, Path(logs / f'{index}.out').read_text(),
                        Path(logs / f'{index}.err').read_text(), changed)
        outcome[case.id] = (case, result, folder)
    return outcome


def test_the_table_is_large_and_covers_every_subcommand_that_reads_input():
    assert len(TABLE) >= 150
    assert len({case.id for case in TABLE}) == len(TABLE)
    commands = {case.command for case in TABLE}
    assert {'study', 'session', 'simulate', 'synthesize', 'identify', 'analyze', 'replay',
            'graph'} <= commands


@pytest.mark.parametrize('case_id', [case.id for case in TABLE])
def test_bad_input_ends_in_one_line_and_changes_nothing(results, case_id):
    case, result, folder = results[case_id]
    lines = result.stderr.splitlines()
    assert result.code == 2, (result.code, result.stderr[-2000:])
    assert len(lines) == 1, result.stderr[-2000:]
    assert lines[0].startswith(f'hvroc {case.command}: error: '), lines[0]
    for name in case.names.format(d=folder).split('|'):
        assert name in lines[0], (name, lines[0])
    assert result.changed == [], result.changed
