"""Where the package's shipped data (config/, urdf/) is, in a source tree and when installed."""

from pathlib import Path

PACKAGE_NAME = 'hvroc_ros'
_SOURCE_TREE = Path(__file__).resolve().parents[2]


def ament_share_directory(package: str) -> Path | None:
    """Return the ament share directory of ``package``, or None without ament or the package."""
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(package))
    except (LookupError, OSError):  # PackageNotFoundError, or AMENT_PREFIX_PATH unset
        return None


def shipped_file(folder: str, name: str) -> Path:
    """Return the path of a file the package ships in ``folder`` (``config``, ``urdf``, ...).

    A source checkout or editable install has the folders next to the package; a colcon install
    has them in ``share/hvroc_ros`` (found through the ament index). The source tree wins.

    Raises
    ------
    FileNotFoundError
        If neither place has the file; the message lists the places searched.
    """
    candidates = [_SOURCE_TREE / folder / name]
    share = ament_share_directory(PACKAGE_NAME)
    if share is not None:
        candidates.append(share / folder / name)
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    searched = ', '.join(str(c) for c in candidates)
    note = '' if share is not None else f'; {PACKAGE_NAME} is not in the ament index'
    raise FileNotFoundError(f'{name} not found (searched: {searched}{note})')


def config_file(name: str) -> Path:
    """Return the path of a shipped configuration file, e.g. ``subject_paper.yaml``."""
    return shipped_file('config', name)
