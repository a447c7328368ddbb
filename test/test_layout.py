"""The package's folders: which floor may import which, and one node in one place.

Read from the source with :mod:`ast` (every import, including those inside functions), and from
setup.py's console scripts for the nodes, so that a module moved to the wrong folder or an
import that runs back up the floors fails here, at review, not in a maintainer's head.
docs/architecture.md states the same rules for people.
"""

import ast
import re
from collections import defaultdict
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / 'hvroc_ros'

# Lowest floor first. A module may import its own floor and the floors below it, never above.
FLOORS = (
    ('__init__', 'core'),  # the package's __init__ holds its version only
    ('io',),
    ('contract', 'graph', 'driver_profiles'),
    ('trial',),
    ('ros',),
    ('sim', 'task', 'human', 'automation', 'recording', 'robot', 'display'),
    ('analysis',),
    ('offline',),
    ('run',),
    ('replay',),
    ('study',),
    ('cohort',),
    ('commands', 'cli', '__main__'),
)
FLOOR = {part: level for level, parts in enumerate(FLOORS) for part in parts}
NODE_FOLDERS = FLOORS[5]
# Shared with the offline tools as well as the nodes: these floors are not any one node's.
SHARED_FLOORS = ('core', 'io', 'contract', 'graph', 'driver_profiles')
MAX_FACES_PER_FOLDER = 3


def module_names() -> dict[str, Path]:
    names = {}
    for path in PACKAGE.rglob('*.py'):
        parts = path.relative_to(REPO).with_suffix('').parts
        if parts[-1] == '__init__':
            parts = parts[:-1]
        names['.'.join(parts)] = path
    return names


MODULES = module_names()


def imports_of(name: str) -> set[str]:
    """Return the package modules that ``name`` imports (a package import counts as itself)."""
    found = set()
    for node in ast.walk(ast.parse(MODULES[name].read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith('hvroc_ros'))
        elif isinstance(node, ast.ImportFrom) and (node.module or '').startswith('hvroc_ros'):
            assert node.level == 0, f'{name} uses a relative import'
            for alias in node.names:
                full = f'{node.module}.{alias.name}'
                found.add(full if full in MODULES else node.module)
    found.discard(name)
    return found


GRAPH = {name: imports_of(name) for name in MODULES}


def floor_part(name: str) -> str:
    """Return the folder (or top-level module) that places ``name`` on a floor."""
    parts = name.split('.')
    return parts[1] if len(parts) > 1 else '__init__'


def closure(name: str) -> set[str]:
    seen, todo = set(), [name]
    while todo:
        current = todo.pop()
        if current in seen:
            continue
        seen.add(current)
        todo.extend(GRAPH[current])
        parts = current.split('.')  # importing a module runs its packages' __init__ too
        todo.extend('.'.join(parts[:i]) for i in range(1, len(parts)))
    return seen


def node_entry_points() -> dict[str, str]:
    """Return {console script: module} of the nodes in setup.py."""
    text = (REPO / 'setup.py').read_text()
    scripts = dict(re.findall(r"'(\w+) = (hvroc_ros[\w.]+):\w+'", text))
    return {
        script: module
        for script, module in scripts.items()
        if not module.startswith(('hvroc_ros.cli', 'hvroc_ros.commands'))
    }


def test_every_folder_and_top_level_module_has_a_floor():
    unplaced = {floor_part(name) for name in MODULES} - set(FLOOR)
    assert not unplaced, f'add these to FLOORS and to docs/architecture.md: {sorted(unplaced)}'


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    return [
        f'{name} -> {target}'
        for name, targets in graph.items()
        for target in targets
        if FLOOR[floor_part(target)] > FLOOR[floor_part(name)]
    ]


def test_no_import_runs_up_the_floors():
    assert not upward_imports(GRAPH)


@pytest.mark.parametrize('name', sorted(n for n in MODULES if floor_part(n) not in ('ros',)))
def test_rclpy_stays_in_ros_and_in_the_node_faces(name):
    tree = ast.parse(MODULES[name].read_text())
    uses_rclpy = any(
        (isinstance(n, ast.Import) and any(a.name.split('.')[0] == 'rclpy' for a in n.names))
        or (isinstance(n, ast.ImportFrom) and (n.module or '').split('.')[0] == 'rclpy')
        for n in ast.walk(tree)
    )
    face = name in node_entry_points().values() or name.endswith('node_base')
    pure = FLOOR[floor_part(name)] <= FLOOR['trial'] or floor_part(name) == 'analysis'
    if pure or (floor_part(name) in NODE_FOLDERS and not face):
        assert not uses_rclpy, f'{name} imports rclpy but is not a node face nor in ros/'


def misplaced_modules(
    entry_points: dict[str, str], folders: dict[str, str] | None = None
) -> list[str]:
    """Return the modules that one node alone uses, outside that node's folder.

    ``folders`` overrides where a node's face is taken to live (for the failing case).
    """
    users = defaultdict(set)
    for script, module in entry_points.items():
        for name in closure(module):
            users[name].add(script)
    folders = {
        **{script: module.rsplit('.', 1)[0] for script, module in entry_points.items()},
        **(folders or {}),
    }
    misplaced = []
    for name, scripts in users.items():
        if len(scripts) != 1 or floor_part(name) in SHARED_FLOORS:
            continue
        folder = folders[next(iter(scripts))]
        if name != folder and not name.startswith(folder + '.'):
            misplaced.append(f'{name} (used only by {next(iter(scripts))})')
    return misplaced


def test_a_module_only_one_node_uses_lives_in_that_nodes_folder():
    assert not misplaced_modules(node_entry_points())


def test_no_folder_holds_more_than_three_node_faces():
    faces = defaultdict(list)
    for script, module in node_entry_points().items():
        faces[module.rsplit('.', 1)[0]].append(script)
    crowded = {
        folder: names for folder, names in faces.items() if len(names) > MAX_FACES_PER_FOLDER
    }
    assert not crowded, crowded
    assert len(node_entry_points()) >= 9  # the parse found the nodes


def test_the_checks_report_a_misplaced_module_and_an_upward_import():
    """Each rule can fail: a sim-only module seen from another folder, an io -> analysis arrow."""
    moved = misplaced_modules(node_entry_points(), {'mass_damper_sim': 'hvroc_ros.task'})
    assert 'hvroc_ros.sim.safety (used only by mass_damper_sim)' in moved
    arrow = {'hvroc_ros.io.files': {'hvroc_ros.analysis.parity'}}
    assert upward_imports(arrow) == ['hvroc_ros.io.files -> hvroc_ros.analysis.parity']


def test_the_architecture_page_names_every_folder_and_top_level_module():
    page = (REPO / 'docs' / 'architecture.md').read_text()
    folders = {p.parent.name + '/' for p in PACKAGE.glob('*/__init__.py')}
    modules = {p.name for p in PACKAGE.glob('*.py') if p.name != '__init__.py'}
    unnamed = sorted(name for name in folders | modules if f'`{name}`' not in page)
    assert not unnamed, f'docs/architecture.md does not name {unnamed}'
