"""Dataset-level files of a study root (BIDS-like): description, participants table, README.

Only pseudonyms and study facts (condition order, pilot flag, completion, simulated or not) go
into them: no personal data. They are derived from the participants' folders and rewritten
atomically whenever ``hvroc group`` or ``hvroc cohort`` runs on the root.
"""

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from hvroc_ros import __version__
from hvroc_ros.io.files import write_json, write_text
from hvroc_ros.io.session_layout import DATASET_FILES

PARTICIPANT_COLUMNS = ('participant_id', 'order', 'pilot', 'completed', 'simulated')
PARTICIPANT_SIDECAR = {
    'participant_id': {'Description': 'pseudonym (study code); no name, no birth date'},
    'order': {'Description': 'assisted condition order, counterbalanced from the pseudonym',
              'Levels': {'high-low': 'high variability first', 'low-high': 'low first'}},
    'pilot': {'Description': 'pilot participant, left out of confirmatory analyses',
              'Levels': {'true': 'pilot', 'false': 'not a pilot'}},
    'completed': {'Description': 'every block and questionnaire of the procedure done',
                  'Levels': {'true': 'complete', 'false': 'not (yet) complete'}},
    'simulated': {'Description': 'a simulated participant (--sim-human or hvroc cohort)',
                  'Levels': {'true': 'simulated', 'false': 'a person'}},
}
README_TEXT = """HVROC haptic study (hvroc_ros)
==============================

One folder per participant, sub-<pseudonym>/, with ses-01 (human-only block), ses-02 and ses-03
(the assisted blocks "high" and "low" in the counterbalanced order), each with its rosbag2 MCAP
runs and beh/ questionnaire answers; model/ holds the identified model and the automation gains,
report/ the participant's report and metrics.json. participants.tsv lists the participants;
participants.json describes its columns. Written by hvroc_ros {version}.

Virtual participants (hvroc cohort) have no bags: their blocks are simulated at the core level,
and model/virtual_participant.json holds their true and identified models.
"""


def tsv_value(value: Any) -> str:
    """Format one TSV cell: booleans as true/false, None as n/a (BIDS), tabs and newlines out."""
    if value is None:
        return 'n/a'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    return ' '.join(str(value).split())


def write_tsv(path: Path, columns: Sequence[str], rows: Sequence[Mapping[str, Any]]) -> Path:
    """Write a TSV file with a header row (atomically, 0600)."""
    lines = ['\t'.join(columns)]
    lines += ['\t'.join(tsv_value(row.get(column)) for column in columns) for row in rows]
    return write_text(path, '\n'.join(lines) + '\n')


def write_dataset_files(root: Path, rows: Sequence[Mapping[str, Any]]) -> list[Path]:
    """Write the dataset-level files of a study root; ``rows`` have PARTICIPANT_COLUMNS."""
    description, table, sidecar, readme = (root / name for name in DATASET_FILES)
    write_json(description, {
        'Name': 'HVROC haptic study: human-variability-respecting optimal control',
        'BIDSVersion': '1.9.0',
        'DatasetType': 'raw',
        'Authors': ['n/a'],
        'GeneratedBy': [{'Name': 'hvroc_ros', 'Version': __version__}],
        'ReferencesAndLinks': ['arXiv:2408.08620'],
    }, indent=2)
    write_tsv(table, PARTICIPANT_COLUMNS, rows)
    write_json(sidecar, PARTICIPANT_SIDECAR, indent=2)
    write_text(readme, README_TEXT.format(version=__version__))
    return [description, table, sidecar, readme]
