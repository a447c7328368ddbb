"""Run one session: start the node graph of its mode, record it, stop it cleanly, summarise.

Order. The recorder starts first (it subscribes to everything). Each other node subscribes to its
inputs only once its own outputs have the subscribers the node table counts for them, and the
sim takes its first step only once ``/hvroc/state`` has all of its subscribers and the live graph
holds no foreign endpoint; so readiness propagates through the graph and nothing published is
missed by the recorder. The sim exits after the step the scheduler announced as ``finished``;
then the runner stops the others with SIGINT in the table's stop order (the recorder last, after
a short drain), escalating to SIGTERM / SIGKILL by pid only.

Output: the study layout of :mod:`hvroc_ros.io.session_layout`, ``OUT/sub-<ID>/ses-<NN>/`` with
``session.json``, the bag ``run-<NN>/`` and, next to it, ``run-<NN>_params.yaml`` (the run file),
``run-<NN>_report.json`` (the sim's report), ``run-<NN>_logs/<node>.log`` and the sim's and the
recorder's live status files (``run-<NN>_<node>_status.json``), which the operator console
(:mod:`hvroc_ros.run.console`) reads while the run goes on.

Discovery: simulated sessions run with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless told
otherwise (``discovery``, or ``$HVROC_DISCOVERY_RANGE``), on a DDS domain of their own unless
``ROS_DOMAIN_ID`` is set (:mod:`hvroc_ros.run.domain`).
"""

import json
import os
import re
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from hvroc_ros import graph
from hvroc_ros.io.bag_repair import repair_if_needed
from hvroc_ros.io.files import private_dir
from hvroc_ros.io.node_config import node_defaults
from hvroc_ros.io.session_layout import allocate_run, open_session, run_paths, update_run
from hvroc_ros.run.console import OperatorConsole, RunLabel
from hvroc_ros.run.dds_profile import dds_environment
from hvroc_ros.run.domain import session_domain
from hvroc_ros.run.processes import POLL_S, NodeHost, NodeProcesses
from hvroc_ros.run.run_file import (
    bridge_report_path,
    display_report_path,
    run_record,
    safety_line,
    write_run_parameters,
)
from hvroc_ros.run.spec import (
    DISCOVERY_ENV,
    DISCOVERY_RANGES,
    SessionError,
    SessionInputs,
    SessionSpec,
    check_spec,
)
from hvroc_ros.run.summary import summarise, telemetry
from hvroc_ros.trial.quality import RunQuality

DRAIN_S = 0.5  # after the sim's last step, before the recorder is stopped
TRACEBACK_LAST_LINE = re.compile(r'^[A-Za-z_][\w.]*(Error|Exception): ')


@dataclass(frozen=True)
class SessionResult:
    """Outcome of :func:`run_session`.

    Attributes
    ----------
    ok : bool
        The run serves its block: the sim finished the schedule, the bag was closed, no node
        logged an error outside the trials and enough analysed reaches are valid
        (:class:`hvroc_ros.run.summary.RunSummary`).
    bag : Path
    session_dir : Path
    run : int
    report : dict
        The sim's run report (steps, rate, timing in realtime).
    summary : str
        The one-line summary.
    exit_codes : dict of str to int
    domain : str
        The ROS_DOMAIN_ID the graph ran on.
    status : str
        The summary's status (``ok``, ``degraded``, ``refused``, ...).
    quality : RunQuality or None
        The per-trial data quality (None if the bag is unreadable).
    """

    ok: bool
    bag: Path
    session_dir: Path
    run: int
    report: dict
    summary: str
    exit_codes: dict[str, int]
    domain: str
    status: str = 'FAILED'
    quality: RunQuality | None = None


def node_environment(spec: SessionSpec) -> dict[str, str]:
    """Return the nodes' environment: discovery range, unbuffered output."""
    env = dict(os.environ)
    choice = (
        spec.discovery or env.get(DISCOVERY_ENV)
        or ('localhost' if spec.on_this_machine else 'inherit')
    )
    if choice != 'inherit':
        if choice not in DISCOVERY_RANGES:
            raise SessionError(
                f'{DISCOVERY_ENV}={choice!r}: expected one of '
                f'{sorted(DISCOVERY_RANGES)} or inherit'
            )
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = DISCOVERY_RANGES[choice]
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    env.update(dds_environment(spec.on_this_machine, env))
    return env


INPROCESS = 'inprocess'  # the one process of the in-process transport (and its log's name)
INPROCESS_MODULE = 'hvroc_ros.ros.inprocess'


def process_names(spec: SessionSpec) -> tuple[str, str]:
    """Return the names of the processes that hold the sim and the recorder."""
    if spec.transport == 'inprocess':
        return INPROCESS, INPROCESS
    return graph.SIM, graph.RECORDER


def _start(spec: SessionSpec, processes: NodeProcesses, mode: graph.Mode) -> None:
    """Start the graph: one process per node, or all of them in one."""
    if spec.transport == 'inprocess':
        processes.start_module(INPROCESS, INPROCESS_MODULE, [n.name for n in graph.nodes(mode)])
        return
    for node in graph.nodes(mode):
        processes.start(node)


def last_error(log: Path) -> str:
    """Return the text of the last error a node logged (rclpy's ``[ERROR] [t] [node]: text``).

    A node that failed while it was being built logged nothing yet: then the exception line
    that ends its traceback (``package.module.SomeError: text``).
    """
    if not log.exists():
        return ''
    lines = log.read_text(errors='replace').splitlines()
    errors = [line for line in lines if '[ERROR]' in line]
    if errors:
        return errors[-1].partition(']: ')[2].strip()
    if 'Traceback (most recent call last):' in lines:
        raised = [line for line in lines if TRACEBACK_LAST_LINE.match(line)]
        return raised[-1].strip() if raised else ''
    return ''


def _host_lost(processes: NodeProcesses) -> str:
    """Say that the node host died (killed: the OOM killer, a SIGKILL), if it did; else ''."""
    host = processes.host
    if host is None or host.returncode in (None, 0):
        return ''
    return f'the node host ended ({host.returncode}), and its nodes with it'


def _early_exit(processes: NodeProcesses, early: dict[str, int]) -> str:
    """Say which nodes ended before the sim, with their exit codes and last logged errors.

    A lost host is the one cause: its nodes' ends, signalled by its death, follow from it.
    """
    if lost := _host_lost(processes):
        return lost
    parts = []
    for name, code in early.items():
        error = last_error(processes.log_dir / f'{name}.log')
        parts.append(f'{name} exited early ({code})' + (f': {error}' if error else ''))
    return '; '.join(parts)


def _supervise(
    spec: SessionSpec, processes: NodeProcesses, mode: graph.Mode,
    poll: Callable[[], None] = lambda: None,
) -> str:
    """Start the graph, wait for the sim to end, stop everything; return why it failed, or ''.

    ``poll`` is called on every turn of the wait (the operator console's status reading).
    """
    interrupted: list[int] = []
    # Only the main thread may take signals; a session run from a worker thread (a Dask task of
    # hvroc cohort) is stopped with its worker process, whose exit stops the node processes.
    previous = {
        sig: signal.signal(sig, lambda s, _: interrupted.append(s))
        for sig in (signal.SIGINT, signal.SIGTERM)
    } if threading.current_thread() is threading.main_thread() else {}
    failure = ''
    sim, recorder = process_names(spec)
    try:
        _start(spec, processes, mode)
        started = time.monotonic()
        while True:
            # One look per turn: the sim exiting between two looks would count as early.
            exited = processes.exited()
            if sim in exited:
                break
            if exited:
                failure = _early_exit(processes, exited)
                break
            if interrupted:
                failure = 'interrupted'
                break
            if spec.timeout_s is not None and time.monotonic() - started > spec.timeout_s:
                failure = f'timeout after {spec.timeout_s} s'
                break
            poll()
            time.sleep(POLL_S)
        if not failure and (sim_code := processes.procs[sim].returncode) != 0:
            # 1 is the sim's own "not finished"; anything else, a signal or a crash.
            failure = _host_lost(processes) or (
                'the sim did not finish' if sim_code == 1 else f'the sim exited with {sim_code}'
            ) + ' (see its log)'
        processes.stop([sim])
        sim_ended = time.monotonic()
        *others, last = graph.stop_groups(mode)
        for group in others:
            processes.stop(list(group))
        # The recorder gets DRAIN_S after the sim's last step; the other nodes' stops count.
        drain = 0.0 if failure or sim == recorder else DRAIN_S
        time.sleep(max(0.0, sim_ended + drain - time.monotonic()))
        processes.stop(list(last))
    finally:
        processes.stop(list(processes.procs))
        processes.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    code = processes.procs[recorder].returncode
    if not failure and code != 0:
        failure = f'the recorder exited with {code} (see its log)'
    return failure


def _read_report(path: Path) -> dict:
    """Return a node's JSON report, or {} if the node wrote none (killed, or not started)."""
    return json.loads(path.read_text()) if path.exists() else {}


def run_session(spec: SessionSpec, console: OperatorConsole | None = None) -> SessionResult:
    """Run one session: start the graph, wait for the sim to finish, stop, summarise.

    ``console`` shows the run live while it goes (:mod:`hvroc_ros.run.console`); the summary
    line is the caller's to print.

    Raises
    ------
    SessionError, HvrocError
        Invalid spec or layout, or a domain holding another graph (before anything is started).
    """
    inputs = check_spec(spec)
    env = node_environment(spec)
    if spec.transport == 'inprocess':
        # No message crosses DDS; without discovery the process neither hears nor disturbs
        # another graph, so no domain of its own is needed.
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
        return _run(spec, inputs, env, env.get('ROS_DOMAIN_ID', '0'), console)
    # The node host imports the node modules while the probe listens; a refused session ends it
    # before it forked any node.
    host = NodeHost(graph.nodes(spec.mode))
    try:
        with session_domain(spec.mode, env, choose=spec.on_this_machine,
                            listening=lambda: host.start(env)) as domain:
            return _run(spec, inputs, env, domain, console, host)
    finally:
        host.close()


def _run(
    spec: SessionSpec, inputs: SessionInputs, env: dict[str, str], domain: str,
    console: OperatorConsole | None, host: NodeHost | None = None,
) -> SessionResult:
    mode = spec.mode
    session_dir = open_session(
        spec.out,
        spec.participant,
        spec.session,
        condition=spec.condition,
        order=spec.order or spec.condition,
        gains_path=spec.gains,
        extra={'simulated_participant': spec.sim_human, 'pilot': spec.pilot},
    )
    run, bag = allocate_run(session_dir)
    paths = run_paths(session_dir, run)
    report_file = paths.report
    parameters = write_run_parameters(spec, inputs, paths.params, bag, report_file)
    processes = NodeProcesses(paths.params, private_dir(paths.logs), env, host)
    record = run_record(spec, parameters)
    update_run(
        session_dir, run, status='recording', ros_domain_id=domain, transport=spec.transport,
        pilot=spec.pilot, pilot_input=spec.pilot_input, **record,
    )
    if console and console.mode != 'quiet':
        console.say(safety_line(record['safety_limits']))
    label = f'{session_dir.parent.name}/{session_dir.name}/run-{run:02d}'
    pace = 'lockstep' if spec.lockstep else 'realtime'
    transport = ' in-process' if spec.transport == 'inprocess' else ''
    watch = console.watch(RunLabel(
        spec.participant, f'{session_dir.name}/run-{run:02d}', spec.condition, pace + transport,
        parameters['/**/task_scheduler']['ros__parameters'].get(
            'trials', node_defaults('task_scheduler')['trials']),
    ), report_file, paths.logs) if console else None
    try:
        failure = _supervise(spec, processes, mode, watch.poll if watch else lambda: None)
    finally:
        if watch:
            watch.close()
    report = _read_report(report_file)
    failure = report.get('refused', failure)
    pilot = f' PILOT ({spec.pilot_input})' if spec.pilot else ''
    head = f'hvroc session: {label} {spec.condition} {pace}{transport}{pilot}'
    # A killed recorder leaves an unclosed bag: repair it here, so the summary and the next
    # reader see what it holds.
    killed = processes.procs[process_names(spec)[1]].returncode != 0
    summary = summarise(head, bag, report, failure, repair_if_needed(bag) if killed else None)
    finished = not failure and report.get('finished')
    # The rest bias the bridge's zeroing measured (docs/real_robot.md, 'Zeroing the force
    # estimate'), if it ran.
    force_bias = _read_report(bridge_report_path(report_file)).get('force_bias')
    update_run(
        session_dir,
        run,
        status=('refused' if summary.status == 'refused' else 'complete') if finished
        else 'interrupted',
        accepted=summary.ok,
        message_count=summary.message_count,
        errors=summary.errors,
        summary=summary.line,
        **(summary.quality.as_record() if summary.quality else {}),
        telemetry=telemetry(report, _read_report(display_report_path(report_file))),
        **({'force_bias': force_bias} if force_bias else {}),
    )
    codes = {name: proc.returncode for name, proc in processes.procs.items()}
    return SessionResult(
        summary.ok, bag, session_dir, run, report, summary.line, codes, domain, summary.status,
        summary.quality,
    )
