"""Benchmark of the session recorder in a realistic realtime session at a 1 kHz state rate.

Runs one realtime session of the live graph (``SessionSpec(sim_human=True, lockstep=False,
condition='human')``, one process per node, over DDS) with a 1 kHz subject, dt = 1 ms and
N = 1000 (the same 1 s reach as the paper's dt = 10 ms, N = 100). The subject's cost and noise
values are the paper's, identified for dt = 10 ms: fine for a load test, not for the figures of
the study. The number of trials is chosen from the schedule (``config/session.yaml``:
start_delay + trials * ((N - 1) dt + hold_time)) so that the session lasts about ``--minutes``.

Measured, all in the same run:

- dropped messages per topic: published - recorded (``bag_info``). Published is the sim's step
  count + 1 (its ``run-NN_report.json``) for ``/hvroc/state``, the schedule for the events
  (3 per trial + ``finished``) and the target (one per trial + the initial one). The answerers
  (sim_human, hvroc_automation) do not count what they publish, so a probe process subscribes to
  the two wrench topics too (same QoS request as the recorder) and published is taken as the
  stamps seen by the probe or the bag; "drop" is then a stamp the probe saw and the bag lacks.
  The bag's state stamps are also checked for gaps and duplicates.
- recorder throughput: recorded messages (bag log_time inside the window) / window wall time,
  where the window runs from the sim's first step to its last (sampled every ``--sample-s``).
- CPU share: utime + stime from ``/proc/<pid>/stat`` of each node process (children of this
  process, found by their ``-m <module>`` command line, nodes from hvroc_ros.graph), CPU s /
  wall s over the window, in % of one core; plus the whole machine (``/proc/stat``) and what
  the other processes on it used (the VM is shared; other engineers run tests).
- recorder receive lag: bag log_time (recorder's receive time) - the state's nominal stamp.
- baseline: ``bench/bench_recorder_io.py``'s ``run_writer`` (BagWriter alone, zstd, flush +
  fsync every 0.5 s of data, as the recorder is configured) on this session's topic mix, and on
  that script's own 5102 msg/s mix, best of ``--repeat``, run just before the session.
  "recorder needs X %" = recorder throughput / writer-alone throughput.

The machine load (``os.getloadavg``) is printed next to every figure. Everything is written
under ``--out`` (default: a new directory in /tmp), with the figures in ``bench_recorder.json``.

Set your own DDS domain: ``ROS_DOMAIN_ID=91 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``.

Usage: .venv/bin/python bench/bench_recorder.py [--minutes 5] [--out DIR] [--no-probe]
    [--baseline-seconds 20] [--repeat 3] [--sample-s 0.2]
"""

import argparse
import importlib.util
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import yaml

from hvroc_ros import graph
from hvroc_ros.io.bag import bag_info
from hvroc_ros.io.paths import config_file
from hvroc_ros.ros.messages import (
    AUTOMATION_WRENCH_TOPIC,
    EVENTS_TOPIC,
    HUMAN_WRENCH_TOPIC,
    STATE_TOPIC,
    TARGET_TOPIC,
    cdr_header_stamp_ns,
)
from hvroc_ros.run.runner import run_session
from hvroc_ros.run.spec import SessionSpec
from hvroc_ros.task.schedule import ScheduleConfig, TaskSchedule, alternating_targets

DT = 0.001
HORIZON = 1000
PARTICIPANT = 'B01'
MODE = graph.Mode()  # what SessionSpec(sim_human=True) starts: the robot chain included
NODES = tuple(node.name for node in graph.nodes(MODE))
WRENCH_TOPICS = (HUMAN_WRENCH_TOPIC, AUTOMATION_WRENCH_TOPIC)
STAMPED_TOPICS = (STATE_TOPIC, *WRENCH_TOPICS, TARGET_TOPIC)
CLK_TCK = os.sysconf('SC_CLK_TCK')

PROBE = r"""
import sys
import numpy as np
import rclpy
from geometry_msgs.msg import PointStamped, WrenchStamped
from rclpy.executors import ExternalShutdownException
from std_msgs.msg import String
from hvroc_ros.ros.messages import (
    AUTOMATION_WRENCH_TOPIC,
    EVENTS_TOPIC,
    HUMAN_WRENCH_TOPIC,
    TARGET_TOPIC,
    cdr_header_stamp_ns,
)
from hvroc_ros.ros.spin import make_executor
from hvroc_ros.recording.node import record_qos

out = sys.argv[1]
rclpy.init()
node = rclpy.create_node('bench_recorder_probe')
stamps = {HUMAN_WRENCH_TOPIC: [], AUTOMATION_WRENCH_TOPIC: [], TARGET_TOPIC: []}
events = []
subs = [
    node.create_subscription(cls, topic, (lambda data, t=topic: stamps[t].append(
        cdr_header_stamp_ns(data))), record_qos(latched=topic == TARGET_TOPIC), raw=True)
    for topic, cls in ((HUMAN_WRENCH_TOPIC, WrenchStamped),
                       (AUTOMATION_WRENCH_TOPIC, WrenchStamped), (TARGET_TOPIC, PointStamped))
]
subs.append(node.create_subscription(String, EVENTS_TOPIC, events.append,
                                     record_qos(latched=True), raw=True))
executor = make_executor()
executor.add_node(node)
print('ready', flush=True)
try:
    while rclpy.ok():
        executor.spin_once(timeout_sec=0.1)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    np.savez(out, events=np.array([len(events)]),
             **{t.strip('/').replace('/', '_'): np.array(s, dtype=np.int64)
                for t, s in stamps.items()})
    print(f'probe: {len(events)} events, ' + ', '.join(f'{t} {len(s)}' for t, s in stamps.items()),
          flush=True)
"""


def load() -> tuple[float, float, float]:
    return os.getloadavg()


def fmt_load(avg: tuple[float, ...]) -> str:
    return '/'.join(f'{x:.2f}' for x in avg)


# -- baseline: BagWriter alone (bench_recorder_io) --------------------------------------------


def import_recorder_io():
    path = Path(__file__).with_name('bench_recorder_io.py')
    spec = importlib.util.spec_from_file_location('bench_recorder_io', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def session_stream(io, seconds: float, trial_ms: int) -> list[tuple[str, int, bytes]]:
    """This session's topic mix: state + 2 wrenches at 1 kHz, target 1 and events 3 per trial."""
    from rclpy.serialization import serialize_message

    makers = {
        STATE_TOPIC: lambda i: io.joint_state(i, 1),
        HUMAN_WRENCH_TOPIC: io.wrench,
        AUTOMATION_WRENCH_TOPIC: io.wrench,
        TARGET_TOPIC: io.target,
        EVENTS_TOPIC: io.event,
    }
    pools = {t: [serialize_message(make(i)) for i in range(io.POOL)] for t, make in makers.items()}
    stream = []
    event_offsets = (0, trial_ms // 3, 2 * trial_ms // 3)
    for ms in range(int(seconds * 1000)):
        t = io.T0 + ms * 1_000_000
        for topic in (STATE_TOPIC, *WRENCH_TOPICS):
            stream.append((topic, t, pools[topic][ms % io.POOL]))
        if ms % trial_ms == 0:
            stream.append((TARGET_TOPIC, t, pools[TARGET_TOPIC][(ms // trial_ms) % io.POOL]))
        if ms % trial_ms in event_offsets:
            stream.append((EVENTS_TOPIC, t, pools[EVENTS_TOPIC][(ms // trial_ms) % io.POOL]))
    return stream


def writer_baseline(io, root: Path, stream, seconds: float, repeat: int, label: str) -> dict:
    """Best of ``repeat`` runs of ``io.run_writer`` (zstd, flush + fsync every 0.5 s of data)."""
    flush_every = round(len(stream) / seconds * 0.5)
    best = None
    for rep in range(repeat):
        cpu0, wall0 = time.process_time(), time.perf_counter()
        io.run_writer(root / f'{label}{rep}', stream, compression='zstd', flush_every=flush_every)
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
        if best is None or wall < best['wall_s']:
            best = {'wall_s': wall, 'cpu_s': cpu}
    best.update(
        messages=len(stream),
        offered_per_s=len(stream) / seconds,
        msgs_per_s=len(stream) / best['wall_s'],
        cpu_us_per_msg=best['cpu_s'] / len(stream) * 1e6,
        load=load(),
    )
    return best


# -- /proc sampling ---------------------------------------------------------------------------


def proc_stat(pid: int) -> tuple[str, int, int] | None:
    """Return (state, ppid, utime + stime [ticks]) of a process, or None if it is gone."""
    try:
        with open(f'/proc/{pid}/stat') as stream:
            text = stream.read()
    except OSError:
        return None
    fields = text[text.rfind(')') + 2 :].split()
    return fields[0], int(fields[1]), int(fields[11]) + int(fields[12])


def node_name(pid: int) -> str | None:
    """Return the node a process runs: the name of the log its output goes to."""
    try:
        output = Path(os.readlink(f'/proc/{pid}/fd/1'))
    except OSError:
        return None
    return output.stem if output.suffix == '.log' else None


def machine_ticks() -> tuple[int, int]:
    """Return (busy, total) jiffies of all CPUs (/proc/stat)."""
    with open('/proc/stat') as stream:
        values = [int(v) for v in stream.readline().split()[1:]]
    user, nice, system, idle, iowait, irq, softirq, steal = (values + [0] * 8)[:8]
    busy = user + nice + system + irq + softirq + steal
    return busy, busy + idle + iowait


class Sampler(threading.Thread):
    """Samples the CPU ticks of the graph's processes (children of this one) and the machine."""

    def __init__(self, period_s: float, sim_log: Path, extra: dict[str, int]) -> None:
        super().__init__(daemon=True)
        self.period_s = period_s
        self.sim_log = sim_log
        self.pids: dict[str, int] = dict(extra)
        self.samples: list[dict] = []
        self.start_index: int | None = None  # first sample after the sim's first step
        self.end_index: int | None = None  # last sample with the sim alive
        self.stop = threading.Event()

    def _find_children(self) -> None:
        me = os.getpid()
        for entry in os.scandir('/proc'):
            if not entry.name.isdigit():
                continue
            pid = int(entry.name)
            if pid in self.pids.values():
                continue
            stat = proc_stat(pid)
            if stat is None or stat[1] != me:
                continue
            name = node_name(pid)
            if name in NODES:
                self.pids[name] = pid

    def run(self) -> None:
        while not self.stop.is_set():
            if any(n not in self.pids for n in NODES):
                self._find_children()
            cpu = {}
            for name, pid in self.pids.items():
                stat = proc_stat(pid)
                if stat is not None and stat[0] not in 'ZX':
                    cpu[name] = stat[2]
            busy, total = machine_ticks()
            sample = {
                't': time.monotonic(),
                'wall_ns': time.time_ns(),
                'cpu': cpu,
                'busy': busy,
                'total': total,
                'load': load(),
            }
            self.samples.append(sample)
            index = len(self.samples) - 1
            if self.start_index is None and self.sim_log.exists():
                if 'starting (realtime)' in self.sim_log.read_text(errors='replace'):
                    self.start_index = index
            elif self.start_index is not None and self.end_index is None:
                if 'mass_damper_sim' in self.pids and 'mass_damper_sim' not in cpu:
                    self.end_index = index - 1
            self.stop.wait(self.period_s)

    def window(self) -> tuple[dict, dict]:
        if self.start_index is None or self.end_index is None:
            raise SystemExit('the sampler did not see the sim start and stop')
        return self.samples[self.start_index], self.samples[self.end_index]

    def lifetime_cpu_s(self, name: str) -> float:
        seen = [s['cpu'][name] for s in self.samples if name in s['cpu']]
        return seen[-1] / CLK_TCK if seen else float('nan')


# -- bag ------------------------------------------------------------------------------------


def read_bag(bag: Path) -> dict[str, dict[str, np.ndarray]]:
    """Return per topic the log times and (stamped topics) header stamps, raw, via mcap."""
    from mcap.reader import make_reader

    info = bag_info(bag)
    log_times: dict[str, list[int]] = {}
    stamps: dict[str, list[int]] = {t: [] for t in STAMPED_TOPICS}
    for name in info.files:
        with open(bag / name, 'rb') as stream:
            for _, channel, message in make_reader(stream).iter_messages(log_time_order=False):
                log_times.setdefault(channel.topic, []).append(message.log_time)
                if channel.topic in stamps:
                    stamps[channel.topic].append(cdr_header_stamp_ns(message.data))
    return {
        topic: {
            'log': np.array(times, dtype=np.int64),
            'stamp': np.array(stamps.get(topic, []), dtype=np.int64),
        }
        for topic, times in log_times.items()
    }


# -- main -----------------------------------------------------------------------------------


def write_subject(path: Path) -> dict:
    """The paper's subject file with dt = 1 ms and N = 1000 (same 1 s reach)."""
    document = yaml.safe_load(config_file('subject_paper.yaml').read_text())
    document['dt'], document['horizon'] = DT, HORIZON
    path.write_text(
        '# bench/bench_recorder.py: the paper subject at dt 1 ms, N 1000 (load test only: cost\n'
        '# and noise are the values identified for dt 10 ms, N 100)\n'
        + yaml.safe_dump(document, sort_keys=False)
    )
    return document


def plan(minutes: float) -> tuple[int, TaskSchedule, dict]:
    """Trials so that the session lasts about ``minutes``, from config/session.yaml."""
    config = yaml.safe_load(config_file('session.yaml').read_text())
    shared = config['/**']['ros__parameters']
    task = config['/**/task_scheduler']['ros__parameters']
    trial_s = (HORIZON - 1) * DT + task['hold_time']
    trials = max(1, math.floor((minutes * 60.0 - task['start_delay']) / trial_s))
    targets = alternating_targets(trials, task['analysed_start'], task['analysed_target'])
    schedule = TaskSchedule(
        ScheduleConfig(
            targets=tuple(targets),
            initial_position=shared['initial_position'],
            samples=HORIZON,
            dt=DT,
            start_delay=task['start_delay'],
            hold=task['hold_time'],
            announce_lead=task['announce_lead'],
        )
    )
    return trials, schedule, task


def start_probe(root: Path) -> tuple[subprocess.Popen, Path]:
    out = root / 'probe.npz'
    proc = subprocess.Popen(
        [sys.executable, '-c', PROBE, str(out)],
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    line = proc.stdout.readline()
    if line.strip() != 'ready':
        proc.kill()
        raise SystemExit(f'probe did not start: {line!r}')
    return proc, out


def stop_probe(proc: subprocess.Popen) -> str:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out.strip()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--minutes', type=float, default=5.0, help='session wall time [min]')
    parser.add_argument('--out', type=Path, default=None, help='output directory (new)')
    parser.add_argument('--no-probe', action='store_true', help='no wrench witness process')
    parser.add_argument(
        '--baseline-seconds',
        type=float,
        default=20.0,
        help='simulated data for the writer-only baseline [s]',
    )
    parser.add_argument('--repeat', type=int, default=3, help='baseline runs (best counts)')
    parser.add_argument('--sample-s', type=float, default=0.2, help='/proc sampling period [s]')
    parser.add_argument('--seed', type=int, default=1)
    args = parser.parse_args()

    if 'ROS_DOMAIN_ID' not in os.environ:
        print('WARNING: ROS_DOMAIN_ID is not set; DDS is shared on this machine', file=sys.stderr)
    root = args.out or Path(tempfile.mkdtemp(prefix='hvroc_bench_recorder_', dir='/tmp'))
    root.mkdir(parents=True, exist_ok=True)
    subject_file = root / 'subject_1khz.yaml'
    write_subject(subject_file)
    trials, schedule, task = plan(args.minutes)
    planned_steps = schedule.finished_step
    trial_ms = round(((HORIZON - 1) * DT + task['hold_time']) * 1000)
    print(
        f'hvroc_ros recorder benchmark: {os.cpu_count()} CPUs, out {root}, '
        f'ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "unset")}, '
        f'discovery {os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "unset")}, '
        f'executor {os.environ.get("HVROC_EXECUTOR", "events")}'
    )
    print(
        f'subject {subject_file}: paper subject with dt {DT} s, N {HORIZON} (cost and noise '
        'values unchanged from dt 10 ms: fine for a load test, not for the study figures)'
    )
    print(
        f'session: realtime, condition human, sim_human, {trials} trials x ({HORIZON - 1} x '
        f'{DT} s + hold {task["hold_time"]} s) + start {task["start_delay"]} s = '
        f'{planned_steps} steps = {planned_steps * DT:.1f} s planned'
    )

    # baseline first, with the graph not running
    io = import_recorder_io()
    base_dir = root / 'baseline'
    base_dir.mkdir()
    stream = session_stream(io, args.baseline_seconds, trial_ms)
    base = writer_baseline(io, base_dir, stream, args.baseline_seconds, args.repeat, 'session')
    io_stream = io.build_stream(args.baseline_seconds)
    base_io = writer_baseline(io, base_dir, io_stream, args.baseline_seconds, args.repeat, 'iomix')
    del stream, io_stream

    probe = probe_out = None
    extra = {}
    if not args.no_probe:
        probe, probe_out = start_probe(root)
        extra['probe'] = probe.pid
    sim_log = root / f'sub-{PARTICIPANT}' / 'ses-01' / 'run-01_logs' / 'mass_damper_sim.log'
    sampler = Sampler(args.sample_s, sim_log, extra)
    load_before = load()
    sampler.start()
    spec = SessionSpec(
        PARTICIPANT,
        'human',
        root,
        subject=subject_file,
        sim_human=True,
        trials=trials,
        seed=args.seed,
        lockstep=False,
        timeout_s=planned_steps * DT * 2 + 120,
    )
    started = time.monotonic()
    try:
        result = run_session(spec)
    finally:
        session_wall = time.monotonic() - started
        time.sleep(2 * args.sample_s)
        sampler.stop.set()
        sampler.join()
        probe_line = stop_probe(probe) if probe is not None else ''
    load_after = load()
    print(result.summary)
    if probe_line:
        print(probe_line)
    if not result.ok:
        raise SystemExit('session failed; figures not computed')

    # -- figures ------------------------------------------------------------------------------
    report = result.report
    steps = report['steps']
    info = bag_info(result.bag)
    bag = read_bag(result.bag)
    s0, s1 = sampler.window()
    window_s = s1['t'] - s0['t']
    in_window = sum(
        int(np.count_nonzero((d['log'] >= s0['wall_ns']) & (d['log'] <= s1['wall_ns'])))
        for d in bag.values()
    )
    throughput = in_window / window_s
    loads = [s['load'][0] for s in sampler.samples[sampler.start_index : sampler.end_index + 1]]
    cpu = {
        name: (s1['cpu'][name] - s0['cpu'][name]) / CLK_TCK / window_s
        for name in s0['cpu']
        if name in s1['cpu']
    }
    ours = sum(s1['cpu'][n] - s0['cpu'][n] for n in cpu)
    # /proc/stat on this VM is not always consistent with the per-process times (once its busy
    # ticks were fewer than our processes' own): normalise by the wall time and flag that case.
    busy = s1['busy'] - s0['busy']
    capacity = window_s * CLK_TCK * os.cpu_count()
    tick_rate = (s1['total'] - s0['total']) / (window_s * CLK_TCK * os.cpu_count())
    machine = busy / capacity
    others = (busy - ours) / capacity
    machine_ok = busy >= ours

    # published vs recorded
    dt_ns = round(DT * 1e9)
    state = bag.get(STATE_TOPIC, {'stamp': np.zeros(0, np.int64), 'log': np.zeros(0, np.int64)})
    epoch = int(state['stamp'].min()) if state['stamp'].size else 0
    k = (state['stamp'] - epoch) // dt_ns
    state_missing = (steps + 1) - np.unique(k).size
    state_dupes = k.size - np.unique(k).size
    probe_data = np.load(probe_out) if probe_out is not None and probe_out.exists() else None
    rows = []  # topic, published, how, recorded, dropped, note
    rows.append(
        (
            STATE_TOPIC,
            steps + 1,
            'sim report steps + 1',
            info.topics[STATE_TOPIC].message_count,
            f'{state_missing} stamps missing, {state_dupes} duplicated',
        )
    )
    unanswered = {}
    for topic in WRENCH_TOPICS:
        recorded = info.topics[topic].message_count if topic in info.topics else 0
        in_bag = set(bag.get(topic, {'stamp': []})['stamp'].tolist())
        if probe_data is not None:
            seen = set(probe_data[topic.strip('/').replace('/', '_')].tolist())
            published = len(in_bag | seen)
            lost = len(seen - in_bag)
            how = 'stamps seen by probe or bag'
            note = f'{lost} seen by the probe only; probe missed {len(in_bag - seen)}'
        else:
            published, how, note = len(in_bag), 'bag stamps (no probe)', 'lower bound'
        unanswered[topic] = steps + 1 - published
        note += f'; {unanswered[topic]} of {steps + 1} states unanswered'
        rows.append((topic, published, how, recorded, note))
    n_events = 3 * trials + 1
    probe_events = int(probe_data['events'][0]) if probe_data is not None else None
    rows.append(
        (
            EVENTS_TOPIC,
            n_events,
            '3 per trial + finished',
            info.topics[EVENTS_TOPIC].message_count,
            f'probe saw {probe_events}',
        )
    )
    probe_targets = (
        probe_data[TARGET_TOPIC.strip('/').replace('/', '_')].size
        if probe_data is not None
        else None
    )
    rows.append(
        (
            TARGET_TOPIC,
            trials + 1,
            '1 per trial + initial',
            info.topics[TARGET_TOPIC].message_count,
            f'probe saw {probe_targets}',
        )
    )
    others_topics = [
        t
        for t in info.topics
        if t not in (STATE_TOPIC, *WRENCH_TOPICS, EVENTS_TOPIC, TARGET_TOPIC)
    ]

    lag_ms = (state['log'] - state['stamp']) / 1e6 if state['log'].size else np.zeros(1)
    per_s = np.zeros(0)
    if state['log'].size:
        edges = np.arange(s0['wall_ns'], s1['wall_ns'], 1_000_000_000)
        all_logs = np.concatenate([d['log'] for d in bag.values()])
        per_s = np.histogram(all_logs, bins=edges)[0] if edges.size > 2 else np.zeros(0)
    timing = report.get('timing', {})
    rate = steps / report['wall_s'] if report.get('wall_s') else float('nan')

    # -- print ------------------------------------------------------------------------------
    L = fmt_load
    load_window = s1['load']  # at the end of the window
    print(f'\n{"figure":46s} {"value":>14s}   load avg 1/5/15 min')
    print(f'{"-" * 46} {"-" * 14}   {"-" * 19}')

    def line(name, value, load_avg):
        print(f'{name:46s} {value:>14s}   {L(load_avg)}')

    line('state rate kept [steps/s] (target 1000)', f'{rate:,.1f}', load_window)
    line('  steps / wall [s]', f'{steps} / {report["wall_s"]:.1f}', load_window)
    if timing:
        line(
            '  sim lateness p99 / max [ms]',
            f'{timing["lateness_p99_ms"]:.2f} / {timing["lateness_max_ms"]:.1f}',
            load_window,
        )
        line('  sim deadline misses', f'{timing["misses"]:,}', load_window)
    line(
        f'recorder throughput [msg/s] ({window_s:.1f} s window)', f'{throughput:,.0f}', load_window
    )
    line(
        '  bag messages / first..last log time [msg/s]',
        f'{info.message_count / (info.duration_ns / 1e9):,.0f}',
        load_window,
    )
    if per_s.size:
        line(
            '  per 1 s of window: min / median / max',
            f'{per_s.min():,} / {int(np.median(per_s)):,} / {per_s.max():,}',
            load_window,
        )
    line('writer alone, session mix [msg/s]', f'{base["msgs_per_s"]:,.0f}', base['load'])
    line(
        f'writer alone, bench_recorder_io mix ({base_io["offered_per_s"]:.0f}/s)',
        f'{base_io["msgs_per_s"]:,.0f}',
        base_io['load'],
    )
    line(
        'recorder needs X % of the writer alone',
        f'{100 * throughput / base["msgs_per_s"]:.1f} %',
        load_window,
    )
    rec_cpu_us = (s1['cpu']['recorder'] - s0['cpu']['recorder']) / CLK_TCK / in_window * 1e6
    line(
        'CPU per message: recorder / writer alone [us]',
        f'{rec_cpu_us:.1f} / {base["cpu_us_per_msg"]:.1f}',
        load_window,
    )
    line('  recorder capacity if it had one core [msg/s]', f'{1e6 / rec_cpu_us:,.0f}', load_window)
    for name in (*NODES, 'probe'):
        if name in cpu:
            line(f'CPU share {name} [% of one core]', f'{100 * cpu[name]:.1f} %', load_window)
    line(
        f'CPU machine ({os.cpu_count()} cores) busy / other processes',
        f'{100 * machine:.0f} / {100 * others:.0f} %' if machine_ok else 'n/a',
        load_window,
    )
    print(
        f'  (/proc/stat: busy {busy} ticks, our processes {ours}, all ticks {tick_rate:.2f} x '
        'the nominal count; approximate on this VM)'
    )
    line(
        '  load avg 1 min during window: min / max',
        f'{min(loads):.2f} / {max(loads):.2f}',
        load_window,
    )
    line(
        'recorder receive lag median / p99 / max [ms]',
        f'{np.median(lag_ms):.2f} / {np.percentile(lag_ms, 99):.1f} / {lag_ms.max():.0f}',
        load_window,
    )
    print(
        f'\n{"topic":28s} {"published":>10s} {"recorded":>10s} {"dropped":>8s}  published from; '
        'note'
    )
    for topic, published, how, recorded, note in rows:
        print(
            f'{topic:28s} {published:10,} {recorded:10,} {published - recorded:8,}  {how}; {note}'
        )
    for topic in others_topics:
        print(
            f'{topic:28s} {"?":>10s} {info.topics[topic].message_count:10,} {"":8s}  (not counted)'
        )
    print(
        f'load avg before / after the session: {L(load_before)} / {L(load_after)}; '
        f'session {session_wall:.1f} s wall incl. start-up; bag {result.bag}'
    )

    figures = {
        'command': sys.argv,
        'trials': trials,
        'planned_steps': planned_steps,
        'report': report,
        'window_s': window_s,
        'throughput_msgs_per_s': throughput,
        'messages_in_window': in_window,
        'bag_message_count': info.message_count,
        'per_second_min_median_max': [int(per_s.min()), float(np.median(per_s)), int(per_s.max())]
        if per_s.size
        else None,
        'cpu_share': cpu,
        'cpu_lifetime_s': {n: sampler.lifetime_cpu_s(n) for n in sampler.pids},
        'machine_busy': machine,
        'other_processes_busy': others,
        'machine_stat_consistent': machine_ok,
        'machine_tick_rate': tick_rate,
        'baseline_session_mix': base,
        'baseline_io_mix': base_io,
        'recorder_vs_writer': throughput / base['msgs_per_s'],
        'recorder_cpu_us_per_msg': rec_cpu_us,
        'lag_ms_median_p99_max': [
            float(np.median(lag_ms)),
            float(np.percentile(lag_ms, 99)),
            float(lag_ms.max()),
        ],
        'topics': [
            {
                'topic': t,
                'published': p,
                'published_from': h,
                'recorded': r,
                'dropped': p - r,
                'note': n,
            }
            for t, p, h, r, n in rows
        ]
        + [{'topic': t, 'recorded': info.topics[t].message_count} for t in others_topics],
        'load_before': load_before,
        'load_after': load_after,
        'load_window_min_max': [min(loads), max(loads)],
        'samples': sampler.samples,
        'window_indices': [sampler.start_index, sampler.end_index],
    }
    (root / 'bench_recorder.json').write_text(json.dumps(figures, indent=2, default=float) + '\n')
    print(f'figures: {root / "bench_recorder.json"}')


if __name__ == '__main__':
    main()
