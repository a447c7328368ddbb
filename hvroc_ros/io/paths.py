"""Where the package's shipped data (config/, urdf/) is, in a source tree and when installed."""

from pathlib import Path

PACKAGE_NAME = 'hvroc_ros'


def share_directory() -> Path:
    """Return the folder holding ``config/`` and ``urdf/``.

    A source checkout or editable install has them next to the package; a colcon install has them
    in ``share/hvroc_ros`` (found through the ament index).
    """
    source_tree = Path(__file__).resolve().parents[2]
    if (source_tree / 'config').is_dir() and (source_tree / 'package.xml').is_file():
        return source_tree
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory(PACKAGE_NAME))


def config_file(name: str) -> Path:
    """Return the path of a shipped configuration file, e.g. ``subject_paper.yaml``."""
    return share_directory() / 'config' / name
