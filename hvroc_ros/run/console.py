"""The operator console: a live view of a running session, and progress bars for the study's steps.

Where the figures come from. The runner's process stays free of DDS (no subscription, no
executor thread: a realtime sim must not share an interpreter with a spinning executor, and the
in-process transport's one process is a node process too). So the nodes say how far they are in
small status files next to the run report, replaced atomically every 0.5 s
(:mod:`hvroc_ros.io.status_file`): the sim its step, trial, rate, realtime p99 period, input age
or round trip and safety episodes (``run-NN_mass_damper_sim_status.json``), the recorder its
message count and bytes (``run-NN_recorder_status.json``). The errors are counted in the nodes'
log files (``run-NN_logs/``): every node's, as the summary counts them, not only the sim's. The
runner's supervision loop calls :meth:`SessionWatch.poll` every ``POLL_S``; a poll reads the
files at most every ``READ_PERIOD_S``. That is the simplest design that works for both
transports (the in-process transport runs the same node classes, so they write the same files),
needs no reading of a bag being written, and costs the realtime loop one clock read per step
and one small file write every 0.5 s. The recorder writes its final status after it closed the
bag, so the last figures shown are the bag's.

How it is shown (:func:`output_mode`):

``live``
    Standard output is a terminal: one ``rich`` panel redrawn in place (``rich`` is a well-kept
    library; hand-drawn terminal control would have to handle widths, resizes and non-UTF-8
    terminals itself).
``plain``
    Standard output is not a terminal (CI, a pipe, a file): a plain line at most every
    ``PLAIN_PERIOD_S`` and one with the final figures.
``quiet``
    ``--quiet``: nothing; the caller's summary line is all.

The summary line is printed by the command after the console is closed and is not changed here.
"""

import math
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from rich.console import Console, Group
from rich.live import Live
from rich.panel import Panel
from rich.progress import (
    BarColumn,
    Progress,
    TaskProgressColumn,
    TextColumn,
    TimeElapsedColumn,
)
from rich.table import Table

from hvroc_ros import graph
from hvroc_ros.io.status_file import read_status
from hvroc_ros.run.run_file import status_path

OUTPUT_MODES = ('live', 'plain', 'quiet')
READ_PERIOD_S = 0.25  # the nodes write every 0.5 s; reading twice as often shows each write
PLAIN_PERIOD_S = 5.0
LIVE_REFRESH_PER_S = 4


def output_mode(quiet: bool, stream: TextIO | None = None) -> str:
    """Return ``quiet`` with --quiet, else ``live`` on a terminal and ``plain`` otherwise."""
    if quiet:
        return 'quiet'
    stream = stream or sys.stdout
    return 'live' if stream.isatty() else 'plain'


@dataclass(frozen=True)
class RunLabel:
    """Who and what a session run is, for the panel's head."""

    participant: str
    block: str  # ses-NN/run-NN
    condition: str
    pace: str  # lockstep, realtime, lockstep in-process
    trials: int  # the schedule's n


@dataclass(frozen=True)
class RunFigures:
    """One reading of a run's status files."""

    trials_begun: int  # k of "trial k of n": trials whose first step the sim has taken
    fraction: float  # 0..1 of the schedule, counting the current trial's samples
    steps: int
    wall_s: float
    steps_per_s: float
    period_p99_ms: float | None
    input_kind: str  # age (realtime) or round_trip (lockstep)
    inputs_ms: dict[str, float | None]
    errors: int
    safety: int
    messages: int
    recorded_bytes: int
    finished: bool
    recorder_closed: bool
    invalid: int = 0  # trials marked invalid so far

    @property
    def eta_s(self) -> float | None:
        """Seconds left at the rate so far, or None before there is a rate."""
        if self.finished:
            return 0.0
        if self.fraction <= 0 or self.wall_s <= 0:
            return None
        return self.wall_s * (1 - self.fraction) / self.fraction


def logged_errors(logs: Path) -> int:
    """Count the errors the run's nodes logged so far (rclpy's ``[ERROR]`` lines in their logs).

    Every node's, as the summary counts them, not only the sim's; the logs are small (a node
    logs its parameters and then what goes wrong), so reading them whole is cheap.
    """
    return sum(
        log.read_text(errors='replace').count('[ERROR]') for log in sorted(logs.glob('*.log'))
    )


def read_figures(report: Path, logs: Path, trials: int) -> RunFigures:
    """Read the status files of the run whose report is ``report``, and count its logged errors."""
    sim = read_status(status_path(report, graph.SIM))
    recorder = read_status(status_path(report, graph.RECORDER))
    trial = sim.get('trial')
    samples = sim.get('trial_samples') or 0
    begun = 0 if trial is None else trial + 1  # past n: a top-up trial
    within = sim.get('trial_sample', 0) / samples if samples else 0.0
    fraction = 1.0 if sim.get('finished') else min(max((begun - 1 + within) / trials, 0), 1)
    return RunFigures(
        trials_begun=trials if sim.get('finished') else begun,
        fraction=fraction,
        steps=sim.get('steps', 0),
        wall_s=sim.get('wall_s', 0.0),
        steps_per_s=sim.get('steps_per_s', 0.0),
        period_p99_ms=sim.get('period_p99_ms'),
        input_kind=sim.get('input_kind', ''),
        inputs_ms=sim.get('inputs_ms', {}),
        errors=logged_errors(logs),
        safety=sim.get('safety', 0),
        invalid=sim.get('invalid', 0),
        messages=recorder.get('messages', 0),
        recorded_bytes=recorder.get('bytes', 0),
        finished=bool(sim.get('finished')),
        recorder_closed=bool(recorder.get('closed')),
    )


def _size(n_bytes: int) -> str:
    for unit, scale in (('GB', 1e9), ('MB', 1e6), ('kB', 1e3)):
        if n_bytes >= scale:
            return f'{n_bytes / scale:.1f} {unit}'
    return f'{n_bytes} B'


def _inputs(figures: RunFigures) -> str:
    kind = 'age' if figures.input_kind == 'age' else 'round trip'
    values = ', '.join(
        f'{name} {value:.2f} ms' if value is not None else f'{name} -'
        for name, value in figures.inputs_ms.items()
    )
    return f'{kind} {values}' if values else '-'


def _loop(figures: RunFigures) -> str:
    rate = f'{figures.steps:,} steps, {figures.steps_per_s:,.0f} steps/s'
    if figures.period_p99_ms is not None:
        rate += f', p99 period {figures.period_p99_ms:.2f} ms'
    return rate


def _eta(figures: RunFigures) -> str:
    eta = figures.eta_s
    return '-' if eta is None else f'{math.ceil(eta)} s'


def _trial(label: RunLabel, figures: RunFigures) -> str:
    """Return ``trial k of n``, with the top-up trials past n and the invalid ones."""
    extra = figures.trials_begun - label.trials
    return (f'trial {figures.trials_begun} of {label.trials}'
            + (f' (top-up {extra})' if extra > 0 else '')
            + (f', {figures.invalid} invalid' if figures.invalid else ''))


def plain_line(label: RunLabel, figures: RunFigures) -> str:
    """Return one plain status line (the non-terminal output)."""
    return (
        f'hvroc session: {label.participant} {label.block} {label.condition} {label.pace}: '
        f'{_trial(label, figures)} ({figures.fraction:.0%}, '
        f'ETA {_eta(figures)}), {_loop(figures)}, input {_inputs(figures)}, '
        f'{figures.errors} errors, {figures.safety} safety events, recorder '
        f'{figures.messages:,} messages {_size(figures.recorded_bytes)}'
    )


class SessionWatch:
    """The console's view of one run; :meth:`poll` often, :meth:`close` once."""

    def __init__(
        self, console: 'OperatorConsole', label: RunLabel, report: Path, logs: Path
    ) -> None:
        self.console, self.label, self.report, self.logs = console, label, report, logs
        self._next_read = 0.0
        self._next_line = time.monotonic() + PLAIN_PERIOD_S
        self.figures = read_figures(report, logs, label.trials)
        self._progress = Progress(
            TextColumn('{task.fields[trial]}'),
            BarColumn(bar_width=None),
            TaskProgressColumn(),
            # The ETA from the sim's own figures: rich's estimate wants many small updates.
            TextColumn('ETA {task.fields[eta]}'),
            expand=True,
        )
        self._task = self._progress.add_task(
            'trials', total=label.trials, trial=_trial(label, self.figures), eta='-'
        )
        self._live: Live | None = None
        if console.mode == 'live':
            self._live = Live(
                self._render(), console=console.rich, refresh_per_second=LIVE_REFRESH_PER_S,
                transient=False,
            )
            self._live.start()

    def _render(self) -> Panel:
        figures, label = self.figures, self.label
        self._progress.update(
            self._task, completed=figures.fraction * label.trials, trial=_trial(label, figures),
            eta=_eta(figures),
        )
        table = Table.grid(padding=(0, 2))
        table.add_column(style='bold')
        table.add_column()
        table.add_row('participant', f'{label.participant}   block {label.block}   '
                      f'condition {label.condition}   {label.pace}')
        table.add_row('loop', _loop(figures))
        table.add_row('input', _inputs(figures))
        table.add_row('errors', f'{figures.errors}   safety events {figures.safety}')
        table.add_row(
            'recorder', f'{figures.messages:,} messages, {_size(figures.recorded_bytes)}'
            + (' (bag closed)' if figures.recorder_closed else '')
        )
        return Panel(Group(self._progress, table), title='hvroc session', title_align='left')

    def poll(self) -> None:
        """Read the status files if due and show them (called by the runner every POLL_S)."""
        now = time.monotonic()
        if self.console.mode == 'quiet' or now < self._next_read:
            return
        self._next_read = now + READ_PERIOD_S
        self.figures = read_figures(self.report, self.logs, self.label.trials)
        if self._live is not None:
            self._live.update(self._render())
        elif now >= self._next_line:
            self._next_line = now + PLAIN_PERIOD_S
            self.console.say(plain_line(self.label, self.figures))

    def close(self) -> None:
        """Show the final figures (the nodes have exited: the recorder's are the bag's)."""
        if self.console.mode == 'quiet':
            return
        self.figures = read_figures(self.report, self.logs, self.label.trials)
        if self._live is not None:
            self._live.update(self._render(), refresh=True)
            self._live.stop()
        else:
            self.console.say(plain_line(self.label, self.figures))


class OperatorConsole:
    """What the operator sees while ``hvroc session`` or ``hvroc study`` runs.

    Parameters
    ----------
    mode : str
        One of :data:`OUTPUT_MODES` (see :func:`output_mode`).
    stream : text stream, optional
        Where it writes (default standard output).
    """

    def __init__(self, mode: str, stream: TextIO | None = None) -> None:
        if mode not in OUTPUT_MODES:
            raise ValueError(f'console mode {mode!r}: expected one of {OUTPUT_MODES}')
        self.mode = mode
        # Plain lines are progress, so they go to standard error: standard output keeps the one
        # summary line that scripts read. The live panel is for the terminal standard output is.
        self.stream = stream or (sys.stdout if mode == 'live' else sys.stderr)
        self.rich = Console(file=self.stream, force_terminal=mode == 'live' or None)

    def say(self, line: str) -> None:
        """Print one plain line, at once (a pipe's reader sees it while the run goes on)."""
        print(line, file=self.stream, flush=True)

    def watch(self, label: RunLabel, report: Path, logs: Path) -> SessionWatch:
        """Start showing the run whose sim writes its report to ``report``, logs in ``logs``."""
        return SessionWatch(self, label, report, logs)

    @contextmanager
    def task(self, description: str, total: int) -> Iterator[Callable[[int], None]]:
        """Show a progress bar of ``total`` steps; yield the function that says how many are done.

        Plain mode prints a line at most every ``PLAIN_PERIOD_S`` and one at the end.
        """
        if self.mode == 'live':
            progress = Progress(
                TextColumn(f'{description}'), BarColumn(), TextColumn('{task.completed:.0f} of '
                '{task.total:.0f} steps'), TimeElapsedColumn(), console=self.rich,
            )
            task = progress.add_task(description, total=total)
            with progress:
                yield lambda done: progress.update(task, completed=done)
                progress.update(task, completed=total)
            return
        state: dict[str, Any] = {'next': time.monotonic() + PLAIN_PERIOD_S, 'done': 0}

        def advance(done: int) -> None:
            state['done'] = done
            if self.mode == 'plain' and time.monotonic() >= state['next']:
                state['next'] = time.monotonic() + PLAIN_PERIOD_S
                self.say(f'{description}: {done} of {total} steps')

        yield advance
        if self.mode == 'plain':
            self.say(f'{description}: {total} of {total} steps, done')
