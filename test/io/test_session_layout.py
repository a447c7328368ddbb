"""Study data layout: pseudonyms, permissions, run allocation, atomic sidecar updates."""

import hashlib
import json
import os
import stat
import threading

import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import String

import hvroc_ros
from hvroc_ros.io.bag import BagError, BagWriter
from hvroc_ros.io.session_layout import (
    LayoutError,
    StudyPaths,
    allocate_run,
    close_session,
    open_session,
    read_session,
    run_paths,
    session_dir,
    sha256_file,
    update_run,
    update_session,
    validate_pseudonym,
)


def mode(path):
    return stat.S_IMODE(path.stat().st_mode)


@pytest.fixture
def files(tmp_path):
    config = tmp_path / 'study.yaml'
    config.write_text('controller: {period: 0.001}\n')
    gains = tmp_path / 'gains.yaml'
    gains.write_bytes(b'L: [1.0, 2.0]\n')
    return config, gains


@pytest.fixture
def session(tmp_path, files):
    config, gains = files
    return open_session(
        tmp_path / 'data',
        'P07',
        1,
        condition='A',
        order='AB',
        config_path=config,
        gains_path=gains,
    )


@pytest.mark.parametrize('label', ['P07', '07', 'S012', 'A1B2', 'p3'])
def test_study_codes_are_accepted(label):
    assert validate_pseudonym(label) == label


@pytest.mark.parametrize(
    ('label', 'reason'),
    [
        ('John Smith', 'not a pseudonym'),
        ('john.smith@uni.de', 'not a pseudonym'),
        ('P_07', 'not a pseudonym'),
        ('', 'not a pseudonym'),
        ('P0123456789012345', 'not a pseudonym'),  # 17 characters
        ('Alice', 'looks like a name'),
        ('sub-07', "without 'sub-'"),
        ('19900512', 'looks like a date'),
        ('P12031988', 'looks like a date'),
        ('JS120388', 'looks like a date'),
    ],
)
def test_personal_looking_ids_are_refused_with_the_reason(label, reason, tmp_path):
    with pytest.raises(LayoutError, match=reason) as error:
        open_session(tmp_path / 'data', label, 1, condition='A', order='AB')
    assert 'study code' in str(error.value) or 'sub-' in str(error.value)
    assert not (tmp_path / 'data').exists()  # nothing is created for a refused ID


def test_session_directories_are_owner_only_and_the_sidecar_is_complete(tmp_path, files, session):
    old_umask = os.umask(0)  # even with a permissive umask
    try:
        other = open_session(tmp_path / 'data', 'P08', 2, condition='B', order=['B', 'A'])
    finally:
        os.umask(old_umask)
    root = tmp_path / 'data'
    assert session == root / 'sub-P07' / 'ses-01' == session_dir(root, 'P07', 1)
    for path in (root, root / 'sub-P07', session, other.parent, other):
        assert mode(path) == 0o700, path
    for path in (session / 'session.json', other / 'session.json'):
        assert mode(path) == 0o600, path
    content = read_session(session)
    config, gains = files
    assert content['participant_id'] == 'P07' and content['session'] == 1
    assert (content['condition'], content['order']) == ('A', 'AB')
    assert content['config_sha256'] == hashlib.sha256(config.read_bytes()).hexdigest()
    assert content['gains_sha256'] == hashlib.sha256(gains.read_bytes()).hexdigest()
    assert content['software_version'] == hvroc_ros.__version__
    assert content['start_time'].endswith('Z') and content['stop_time'] is None
    assert content['runs'] == []
    assert read_session(other)['order'] == ['B', 'A']
    assert close_session(session)['stop_time'].endswith('Z')


def test_runs_are_numbered_on_and_a_restart_never_overwrites(tmp_path, files, session):
    number, run_dir = allocate_run(session)
    assert (number, run_dir.name) == (1, 'run-01') and not run_dir.exists()
    update_run(session, 1, status='recording')
    with BagWriter(run_dir) as bag:  # the recorder writes the bag, then "crashes"
        bag.add_connection('/hvroc/task/events', 'std_msgs/msg/String')
        bag.write('/hvroc/task/events', 1, serialize_message(String(data='{}')))

    config, gains = files  # restart: same participant, session and settings
    again = open_session(
        tmp_path / 'data',
        'P07',
        1,
        condition='A',
        order='AB',
        config_path=config,
        gains_path=gains,
    )
    assert again == session
    number, run_dir = allocate_run(session)
    assert (number, run_dir.name) == (2, 'run-02')
    runs = read_session(session)['runs']
    assert [(r['run'], r['status']) for r in runs] == [(1, 'interrupted'), (2, 'allocated')]
    with pytest.raises(BagError, match='exists already'):
        BagWriter(session / 'run-01').open()

    (session / 'run-07').mkdir()  # e.g. copied in by hand: still never reused
    assert allocate_run(session)[0] == 8
    content = update_run(session, 8, status='complete', message_count=3)
    assert content['runs'][-1]['stop_time'].endswith('Z')
    assert content['runs'][-1]['message_count'] == 3


def test_concurrent_allocations_get_distinct_runs(session):
    numbers = []
    threads = [
        threading.Thread(target=lambda: numbers.append(allocate_run(session)[0])) for _ in range(8)
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert sorted(numbers) == list(range(1, 9))
    assert [r['run'] for r in read_session(session)['runs']] == sorted(numbers)


def test_sidecar_updates_are_atomic(session):
    sidecar = session / 'session.json'
    before = sidecar.read_bytes()

    def failing(content):
        content['condition'] = 'half-written'
        raise RuntimeError('crash in the middle of an update')

    with pytest.raises(RuntimeError, match='crash'):
        update_session(session, failing)
    assert sidecar.read_bytes() == before

    with open(sidecar, 'rb') as old:  # held open, so its inode cannot be reused
        update_session(session, lambda content: content.update(note='first'))
        assert sidecar.stat().st_ino != os.fstat(old.fileno()).st_ino  # replaced, not rewritten
        assert old.read() == before  # the old version stayed whole

    stop, errors = threading.Event(), []

    def reader():
        while not stop.is_set():
            try:
                json.loads(sidecar.read_text())
            except json.JSONDecodeError as exc:  # would mean a reader saw a partial file
                errors.append(exc)

    watcher = threading.Thread(target=reader)
    watcher.start()
    try:
        for k in range(100):
            update_session(session, lambda content, k=k: content.update(note='x' * (k * 37)))
    finally:
        stop.set()
        watcher.join()
    assert errors == []
    assert mode(sidecar) == 0o600
    assert sorted(p.name for p in session.iterdir()) == ['.session.lock', 'session.json']


def test_bad_indices_changed_settings_and_unknown_runs_are_refused(tmp_path, session):
    with pytest.raises(LayoutError, match=r'session must be an int in 1\.\.99'):
        open_session(tmp_path / 'data', 'P07', 0, condition='A', order='AB')
    with pytest.raises(LayoutError, match='different values'):
        open_session(tmp_path / 'data', 'P07', 1, condition='B', order='AB')
    with pytest.raises(LayoutError, match='never allocated'):
        update_run(session, 5, status='complete')
    with pytest.raises(LayoutError, match='run status'):
        update_run(session, 1, status='done')
    with pytest.raises(LayoutError, match='does not exist'):
        read_session(tmp_path)


def test_sha256_file_matches_hashlib_and_reports_missing_files(tmp_path):
    path = tmp_path / 'blob'
    path.write_bytes(os.urandom(3 * 1024 + 5))
    assert sha256_file(path, block_size=1024) == hashlib.sha256(path.read_bytes()).hexdigest()
    with pytest.raises(LayoutError, match='cannot hash'):
        sha256_file(tmp_path / 'missing')


def test_study_paths_name_every_file_of_a_participant(tmp_path):
    paths = StudyPaths(tmp_path, 'P07')
    root = tmp_path / 'sub-P07'
    assert paths.state == root / 'study.json'
    assert paths.identified_subject == root / 'model' / 'subject_identified.yaml'
    assert paths.identified_figure == root / 'model' / 'subject_identified.png'
    assert paths.gains('low') == root / 'model' / 'gains_low.npz'
    assert paths.report == root / 'report' / 'sub-P07_report.html'
    assert paths.metrics == root / 'report' / 'metrics.json'
    assert paths.questionnaire_dir(2) == root / 'ses-02' / 'beh'
    assert run_paths(paths.session(1), 3) == (
        root / 'ses-01' / 'run-03', root / 'ses-01' / 'run-03_params.yaml',
        root / 'ses-01' / 'run-03_report.json', root / 'ses-01' / 'run-03_logs',
    )
    with pytest.raises(LayoutError, match='pseudonym'):
        StudyPaths(tmp_path, 'John Doe')


def test_a_run_recorded_by_a_live_process_is_never_marked_interrupted(session):
    """Two sessions on one --out: the first, still recording, keeps 'recording'."""
    import subprocess
    import sys

    script = (
        'import sys, time\n'
        'from hvroc_ros.io.session_layout import allocate_run, update_run\n'
        'run, _ = allocate_run(sys.argv[1])\n'
        "update_run(sys.argv[1], run, status='recording', ros_domain_id='7')\n"
        "print(run, flush=True)\n"
        'sys.stdin.read()\n'  # records until told to stop
    )
    other = subprocess.Popen([sys.executable, '-c', script, str(session)],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert other.stdout.readline().strip() == '1'
        entry = read_session(session)['runs'][0]
        assert entry['pid'] == other.pid and entry['status'] == 'recording'
        assert entry['boot_id'] and entry['pid_started'] > 0
        assert allocate_run(session)[0] == 2  # a second session beside it
        assert read_session(session)['runs'][0]['status'] == 'recording'
    finally:
        other.communicate('', timeout=30)
    assert allocate_run(session)[0] == 3  # its process is gone: now it is stale
    statuses = [r['status'] for r in read_session(session)['runs']]
    assert statuses == ['interrupted', 'interrupted', 'allocated']  # run 2 was this process's
