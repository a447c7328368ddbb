"""Read a recorded session back: task events, states, logged errors, trials cut out (no ROS).

Uses :func:`hvroc_ros.io.bag.read_messages` (rosbags). Trials are located by their ``due_ns``
from the announcements and cut out of ``/hvroc/state`` by stamp (``due_ns + t * dt``), so a
missing state shows up as a gap, not as a shifted trial.
"""

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hvroc_ros import contract
from hvroc_ros.contract import dt_to_ns
from hvroc_ros.io.bag import read_messages
from hvroc_ros.trial.events import Trial, trial_from_event

ROSOUT_TOPIC = '/rosout'
ERROR_LEVEL = 40  # rcl_interfaces/msg/Log ERROR


@dataclass
class Recording:
    """What a session bag holds, decoded.

    Attributes
    ----------
    trials : list of Trial
        From the ``announce`` events, in order.
    events : list of dict
        Every event, in receive order.
    states : dict of int to (float, float, float)
        Stamp [ns] -> (p, v, f).
    errors : list of (str, str)
        (node name, message) of every logged error found in ``/rosout``.
    """

    trials: list[Trial] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)
    states: dict[int, tuple[float, float, float]] = field(default_factory=dict)
    errors: list[tuple[str, str]] = field(default_factory=list)

    @property
    def invalid(self) -> set[int]:
        """Return the trials a node marked invalid (it could not act on them)."""
        return {int(e['trial']) for e in self.events if e['phase'] == 'invalid'}

    @property
    def safety(self) -> dict[str, int]:
        """Return the sim's safety interventions (episodes) per limit, in the order first seen."""
        return dict(Counter(e['limit'] for e in self.events if e['phase'] == 'safety'))

    @property
    def finished(self) -> bool:
        """Return whether the session's last step was recorded."""
        last = next((e for e in self.events if e['phase'] == 'finished'), None)
        return last is not None and int(last['due_ns']) in self.states


def _fingerprint(bag: Path) -> tuple | None:
    """Return the bag's path with each of its files' name, size and modification time.

    None if the bag cannot be looked at: reading it then says why.
    """
    try:
        files = sorted(bag.iterdir()) if bag.is_dir() else [bag]
        stats = [(f.name, f.stat()) for f in files]
        return str(bag.resolve()), tuple((n, st.st_size, st.st_mtime_ns) for n, st in stats)
    except OSError:
        return None


# The last bag decoded in this process: a study reads its human-only block's bag for the run's
# summary and again to identify the participant, who waits for both.
_last_read: dict[tuple, Recording] = {}


def load_recording(bag: str | Path) -> Recording:
    """Decode the events, states and logged errors of a session bag.

    Only their three topics are decoded: the forces, the robot's topics and the diagnostics are
    most of a bag's messages. The last bag decoded is kept: read again unchanged, it is not
    decoded again, and the same Recording is returned (callers do not change it).
    """
    key = _fingerprint(Path(bag))
    if key is not None and key in _last_read:
        return _last_read[key]
    recording = Recording()
    topics = (contract.STATE.name, contract.EVENTS.name, ROSOUT_TOPIC)
    for topic, _, msg in read_messages(bag, topics, require=False):
        if topic == contract.STATE.name:
            stamp = msg.header.stamp.sec * contract.NS_PER_S + msg.header.stamp.nanosec
            recording.states[stamp] = (
                float(msg.position[0]),
                float(msg.velocity[0]),
                float(msg.effort[0]),
            )
        elif topic == contract.EVENTS.name:
            event = contract.decode_event(msg.data)
            recording.events.append(event)
            if event['phase'] == 'announce':
                recording.trials.append(trial_from_event(event))
        elif topic == ROSOUT_TOPIC and msg.level >= ERROR_LEVEL:
            recording.errors.append((msg.name, msg.msg))
    recording.trials.sort(key=lambda trial: trial.index)
    _last_read.clear()
    if key is not None:
        _last_read[key] = recording
    return recording


def trial_positions(
    recording: Recording, *, analysed_only: bool = True
) -> tuple[list[Trial], np.ndarray]:
    """Cut out the complete, valid trials' positions, re-referenced to each trial's first sample.

    A trial some node marked ``invalid`` is left out: its reach is not the model's.

    Returns
    -------
    trials : list of Trial
        The trials kept (complete, and analysed if ``analysed_only``).
    p : (n_trials, N) ndarray
        p(t) - p(0) [m] in world direction.
    """
    kept, rows = [], []
    invalid = recording.invalid
    for trial in recording.trials:
        if (analysed_only and not trial.analysed) or trial.index in invalid:
            continue
        dt_ns = dt_to_ns(trial.dt)
        stamps = [trial.due_ns + t * dt_ns for t in range(trial.samples)]
        if not all(stamp in recording.states for stamp in stamps):
            continue
        p = np.array([recording.states[stamp][0] for stamp in stamps])
        kept.append(trial)
        rows.append(p - p[0])
    samples = kept[0].samples if kept else 0
    return kept, np.array(rows).reshape(len(rows), samples)
