"""A node's live status: a small JSON file replaced atomically every ``period_s`` while it runs.

The operator console (:mod:`hvroc_ros.run.console`) reads these files from the runner's process,
which must stay free of DDS; the file is replaced with :func:`hvroc_ros.io.files.write_json`, so
a reader sees a whole status or the previous one, never a torn one. No fsync: a status is only
worth its next half second, and an fsync per write would cost a realtime loop milliseconds.
"""

import json
import time
from pathlib import Path
from typing import Any

from hvroc_ros.io.files import FileError, write_json

STATUS_PERIOD_S = 0.5


class StatusFile:
    """Writes a node's status to ``path`` at most every ``period_s`` (no path: writes nothing)."""

    def __init__(self, path: str | Path, period_s: float = STATUS_PERIOD_S) -> None:
        self.path = Path(path) if path else None
        self.period_ns = round(period_s * 1e9)
        self._next_ns = 0
        self.failure = ''  # why the last write failed; the status is for a person, not the data

    def due(self) -> bool:
        """Return whether a status should be written now (one clock read when it is not)."""
        return self.path is not None and time.monotonic_ns() >= self._next_ns

    def write(self, status: dict[str, Any]) -> None:
        """Replace the file with ``status`` now (also when not due: the final status)."""
        if self.path is None:
            return
        self._next_ns = time.monotonic_ns() + self.period_ns
        try:
            write_json(self.path, status, fsync=False)
        except FileError as error:
            self.failure = str(error)


def read_status(path: Path) -> dict[str, Any]:
    """Return the status a node last wrote to ``path``, or {} before its first one."""
    try:
        return json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return {}
