"""Sphinx configuration of the hvroc_ros user guide (Markdown pages through myst-parser).

Built with warnings as errors by test/test_docs.py, so a broken link, a missing page in the
toctree or a heading anchor that does not exist fails the tests.
"""

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

# The CLI reference imports hvroc_ros.cli; a source checkout is importable without installing.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import hvroc_ros

project = 'hvroc_ros'
author = 'the hvroc_ros authors'
copyright = 'the hvroc_ros authors, Apache-2.0'
release = hvroc_ros.__version__
version = release

extensions = ['myst_parser', 'sphinxarg.ext']
source_suffix = {'.md': 'markdown'}
root_doc = 'index'
exclude_patterns = ['_build']

# Anchors for headings down to ###, so pages can link to "page.md#the-safety-envelope".
myst_heading_anchors = 3
myst_enable_extensions = ['dollarmath', 'amsmath', 'deflist']

html_theme = 'furo'
html_title = f'hvroc_ros {release}'
html_static_path: list[str] = []

# changelog.md only includes ../CHANGELOG.md; the index lists it by a glob, so a checkout
# without that file builds without the page instead of failing on a missing include.
if not (Path(__file__).resolve().parents[1] / 'CHANGELOG.md').is_file():
    exclude_patterns.append('changelog.md')


def _plain_help(render_list: Callable[..., list]) -> Callable[..., list]:
    """Wrap sphinx-argparse's renderer: help texts are plain text, where '*' is no markup.

    The parsers' help names parameter blocks such as ``/**/display``, which reStructuredText
    would read as the start of strong emphasis; the double-backtick literals of the command
    descriptions are kept as they are.
    """

    def render(items: list, markdown_help: bool, settings: Any = None) -> list:
        items = [item.replace('*', r'\*') if isinstance(item, str) else item for item in items]
        return render_list(items, markdown_help, settings)

    return render


def setup(app: Any) -> dict[str, Any]:
    """Sphinx hook: install the plain-text help renderer before the CLI page is read."""
    import sphinxarg.ext

    sphinxarg.ext.render_list = _plain_help(sphinxarg.ext.render_list)
    return {'parallel_read_safe': True}
