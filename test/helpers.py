"""Shared by the tests: the paper subject, a test gains file, a pure loop, processes of a run."""

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

import numpy as np

from hvroc_ros.automation.controller import TrialAutomation
from hvroc_ros.contract import decode_event, dt_to_ns, encode_event
from hvroc_ros.core.automation import (
    AutomationGains,
    automation_estimator,
    automation_lqr,
)
from hvroc_ros.core.human import HumanModel, SubjectParameters, solve_human
from hvroc_ros.human.participant import HumanSide, SimulatedParticipant
from hvroc_ros.io.gains_file import save_gains
from hvroc_ros.io.paths import config_file
from hvroc_ros.io.subject_file import load_subject
from hvroc_ros.sim.plant import SplitForcePlant
from hvroc_ros.task.schedule import EventCursor, ScheduleConfig, TaskSchedule
from hvroc_ros.trial.events import TrialClock

SUBJECT_FILE = config_file('subject_paper.yaml')
# Fixed automation weights for tests (no synthesis needed): running (q_p, q_v), terminal.
RUNNING_WEIGHTS = (1e6, 0.0)
TERMINAL_WEIGHTS = (1e8, 1e5)
MEASUREMENT_STD = (1e-4, 1e-3)  # m, m/s: the automation estimator's assumed sensor noise


def paper_subject() -> SubjectParameters:
    return load_subject(SUBJECT_FILE).subject


def fixed_weight_gains(model: HumanModel) -> AutomationGains:
    """Automation gains from fixed weights (automation_lqr + automation_estimator)."""
    L_A = automation_lqr(model.plant, RUNNING_WEIGHTS, TERMINAL_WEIGHTS, model.subject.horizon)
    K_A = automation_estimator(
        model.plant, model.problem, model.solution.L, model.moments, np.array(MEASUREMENT_STD)
    )
    return AutomationGains(L_A, K_A, model.solution.L)


def write_test_gains(
    path: Path, subject: SubjectParameters | None = None, variability: str | None = 'low'
) -> Path:
    """Save test gains made for ``subject`` (default the paper's) to ``path``."""
    subject = subject or paper_subject()
    metadata = {} if variability is None else {'variability': variability}
    save_gains(path, fixed_weight_gains(solve_human(subject)), subject, metadata)
    return path


def other_subject() -> SubjectParameters:
    """A subject that differs from the paper's in its effort weight only."""
    subject = paper_subject()
    return replace(subject, R=subject.R * 2)


def pure_session(
    model: HumanModel,
    gains: AutomationGains | None,
    n_trials: int,
    seed: int,
    hold: float = 0.05,
    force_limit: float = 500.0,
) -> tuple[list, np.ndarray, dict]:
    """The node logic of one lockstep session without ROS: returns trials, p (n, N), states."""
    subject = model.subject
    targets = [0.12 if j % 2 == 0 else -0.12 for j in range(n_trials)]
    schedule = TaskSchedule(
        ScheduleConfig(
            targets,
            -0.12,
            subject.horizon,
            subject.dt,
            hold=hold,
            condition='low' if gains else 'human',
        )
    )
    cursor = EventCursor(schedule, 0)
    sim_clock, human_clock, auto_clock = (TrialClock(subject.dt) for _ in range(3))
    plant = SplitForcePlant(
        model.plant, -0.12, (subject.sigma[0], subject.sigma[1]), np.random.default_rng([seed, 1])
    )
    human = HumanSide(
        SimulatedParticipant(model, np.random.default_rng([seed, 2])),
        human_clock,
        reset_at_start=True,
    )
    automation = TrialAutomation(model.plant, gains, auto_clock, force_limit)
    dt_ns = dt_to_ns(subject.dt)
    states = {}
    k = 0
    while True:
        stamp = k * dt_ns
        for phase, fields in cursor.due(k):
            event = decode_event(encode_event(phase, fields))
            for clock in (sim_clock, human_clock, auto_clock):
                clock.add(event)
        sim_clock.observe(stamp)
        states[stamp] = (plant.p, plant.v, plant.effort)
        if sim_clock.is_finished(stamp):
            break
        f_H = human.on_state(stamp, plant.p, plant.v, plant.effort)
        u_A = automation.on_state(stamp, plant.p, plant.v)
        where = sim_clock.locate(stamp)
        plant.step(u_A, f_H, noisy=where is not None and where.t < where.trial.samples - 1)
        starting = sim_clock.starting_at(stamp + dt_ns)
        if starting is not None:
            plant.reset(starting.start)
        k += 1
    trials = [t for t in schedule.trials() if t.analysed]
    p = np.array([[states[t.due_ns + i * dt_ns][0] for i in range(t.samples)] for t in trials])
    return trials, p - p[:, :1], states


def parent_pids() -> dict[int, int]:
    """Return {pid: parent pid} of every live process, in one pass over /proc."""
    parents = {}
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            # Field 4, after "(comm)", which may hold spaces and parentheses.
            parents[int(entry.name)] = int(
                (entry / 'stat').read_text().rsplit(')', 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue  # gone
    return parents


def child_processes(parent: int) -> dict[int, list[bytes]]:
    """Return {pid: argv} of the live processes whose parent is ``parent`` (read from /proc).

    One pass over /proc, reading each process's stat and only a child's command line.
    """
    found = {}
    for pid, ppid in parent_pids().items():
        if ppid != parent:
            continue
        try:
            found[pid] = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
        except OSError:
            continue  # gone
    return found


def descendants(root: int) -> set[int]:
    """Return the pids of the live processes below ``root``, from one pass over /proc."""
    children: dict[int, set[int]] = {}
    for pid, ppid in parent_pids().items():
        children.setdefault(ppid, set()).add(pid)
    found, todo = set(), [root]
    while todo:
        below = children.get(todo.pop(), set()) - found
        found |= below
        todo.extend(below)
    return found


def node_of(pid: int, logs: Path) -> str | None:
    """Return the node whose log in ``logs`` (a resolved path) process ``pid`` writes to.

    Each node process of a run writes its output to its own log there, named after the node.
    """
    try:
        output = Path(os.readlink(f'/proc/{pid}/fd/1'))
    except OSError:
        return None  # gone, or no such stream
    return output.stem if output.parent == logs and output.suffix == '.log' else None


def node_processes(log_dir: Path) -> dict[str, int]:
    """Return {node name: pid} of the live processes whose output goes to a log of ``log_dir``."""
    logs = log_dir.resolve()
    found = {}
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit() and (name := node_of(int(entry.name), logs)) is not None:
            found[name] = int(entry.name)
    return found


def stepping_session(out: Path, trials: int, *options: str) -> tuple[subprocess.Popen, Path]:
    """Start ``hvroc session`` with the simulated participant on the direct path; return it,
    and its logs folder, once its sim steps (or after 60 s, or when it has ended).

    Its stdout and stderr come together through ``communicate()``.
    """
    command = [sys.executable, '-m', 'hvroc_ros.cli', 'session', '--participant', 'P01',
               '--condition', 'human', '--sim-human', '--no-robot', '--trials', str(trials),
               '--out', str(out), *options]
    session = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               text=True)
    logs = out / 'sub-P01' / 'ses-01' / 'run-01_logs'
    sim_log = logs / 'mass_damper_sim.log'
    deadline = time.monotonic() + 60
    while session.poll() is None and time.monotonic() < deadline:
        if sim_log.is_file() and 'starting (' in sim_log.read_text():
            break
        time.sleep(0.02)
    return session, logs


@contextmanager
def stopped(pid: int) -> Iterator[None]:
    """Hold process ``pid`` stopped (SIGSTOP) inside the block; it goes on after it."""
    os.kill(pid, signal.SIGSTOP)
    try:
        yield
    finally:
        os.kill(pid, signal.SIGCONT)
