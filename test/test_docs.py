"""The user guide builds, and every `hvroc` command line it shows is one the real parser takes.

Two guards against docs that drift from the code:

- ``sphinx-build -W`` of ``docs/``: a broken link, a missing page, a heading anchor that does
  not exist or a CLI reference that no longer renders fails (warnings are errors).
- Every ``hvroc ...`` command in a shell code block of README.md and docs/*.md is parsed by
  ``hvroc_ros.cli.build_parser()``: an option that does not exist, a value of the wrong kind
  (``--trials many``), a missing required option or an unknown subcommand fails, and the message
  names the file and the line.

How command lines are found: fenced code blocks whose language is empty, ``bash``, ``sh``,
``shell`` or ``console`` (``text`` blocks hold output, ``yaml`` and ``python`` blocks are not
commands); a line ending in ``\\`` continues on the next; a leading ``$ `` prompt is dropped;
``&&``, ``;`` and ``|`` separate commands; a command is one whose program is ``hvroc`` or
``.venv/bin/hvroc``, after any ``NAME=value`` environment words.

Placeholders: a command whose last word is ``...`` or that has a word in angle brackets
(``<ID>``) is an illustration, not a command, and is skipped. The pages avoid them: they show
sample values (P07, /data/hvroc) so that the commands run as written.

Paths: the parser checks at parse time that input files exist and that output folders can be
written. The docs' sample paths (``/data/hvroc/lab_params.yaml``, a bag of a study not run here)
do not exist on the test machine, so the path-checking types are replaced by plain ``Path``
conversion in the parser under test. Only whether a path exists is relaxed: every other type
(numbers, ranges, seeds, pseudonyms, choices) checks as it does for a user. The sample parameter
file on the lab-day page is checked on its own, by the loader ``--params-file`` uses.
"""

import argparse
import contextlib
import io
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from hvroc_ros.cli import build_parser
from hvroc_ros.commands import _args

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / 'docs'
DOC_FILES = (ROOT / 'README.md', *sorted(DOCS.glob('*.md')))
SHELL_LANGUAGES = {'', 'bash', 'sh', 'shell', 'console'}
# The argparse types that look at the file system; everything else is checked as for a user.
PATH_TYPES = ('existing_file', 'output_file', 'output_dir', 'output_file_or_stdout',
              'params_file')
PROGRAMS = ('hvroc', '.venv/bin/hvroc')
SEPARATORS = {'&&', ';', '|', '||'}
_FENCE = re.compile(r'^\s*(`{3,}|~{3,})\s*(\{[^}]*\}|[^\s`{}]*)')
_ASSIGNMENT = re.compile(r'^[A-Za-z_][A-Za-z0-9_]*=')


def shell_lines(text: str) -> list[tuple[int, str]]:
    """Return (line number, logical line) of every line in the text's shell code blocks."""
    lines: list[tuple[int, str]] = []
    fence: str | None = None
    shell = False
    pending: tuple[int, str] | None = None
    for number, line in enumerate(text.splitlines(), start=1):
        match = _FENCE.match(line)
        if fence is None:
            if match:
                fence = match.group(1)
                # A directive (```{note}, ```{toctree}) is never a shell block.
                language = match.group(2).lower()
                shell = language in SHELL_LANGUAGES
            continue
        if line.strip().startswith(fence) and line.strip().strip(fence[0]) == '':
            fence = None
            continue
        if not shell:
            continue
        start, so_far = pending if pending else (number, '')
        body = line.rstrip()
        if body.endswith('\\'):
            pending = (start, so_far + body[:-1] + ' ')
            continue
        pending = None
        lines.append((start, so_far + body))
    return lines


def hvroc_commands(line: str) -> list[list[str]]:
    """Return the argument lists of the ``hvroc`` commands on one logical shell line."""
    line = line.strip().removeprefix('$ ')
    lexer = shlex.shlex(line, posix=True, punctuation_chars=';&|')
    lexer.whitespace_split = True
    commands, current = [], []
    for word in [*lexer, ';']:
        if word in SEPARATORS:
            while current and _ASSIGNMENT.match(current[0]):
                current.pop(0)
            if current and current[0] in PROGRAMS:
                commands.append(current[1:])
            current = []
        else:
            current.append(word)
    return commands


def is_placeholder(words: list[str]) -> bool:
    """A command written as an illustration: ends with ``...`` or has a ``<...>`` word."""
    ends_open = bool(words) and words[-1] == '...'
    return ends_open or any(re.fullmatch(r'<[^>]+>', word) for word in words)


def _relax_paths(parser: argparse.ArgumentParser) -> None:
    """Replace the path-checking types of ``parser`` and its subparsers by ``Path``."""
    relaxed = {getattr(_args, name) for name in PATH_TYPES if hasattr(_args, name)}
    for action in parser._actions:
        if action.type in relaxed:
            action.type = Path
        if isinstance(action, argparse._SubParsersAction):
            for subparser in action.choices.values():
                _relax_paths(subparser)


def docs_parser() -> argparse.ArgumentParser:
    """The real ``hvroc`` parser, with only the file-system checks of its types relaxed."""
    parser = build_parser()
    _relax_paths(parser)
    return parser


def parse_problem(parser: argparse.ArgumentParser, words: list[str]) -> str | None:
    """Parse one command's words; return the parser's one-line error, or None if it parses."""
    stderr = io.StringIO()
    try:
        with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
            parser.parse_args(words)
    except SystemExit as stop:
        if stop.code not in (0, None):  # --help and --version exit with 0
            return stderr.getvalue().strip() or f'exit code {stop.code}'
    return None


def check_file(path: Path, parser: argparse.ArgumentParser) -> tuple[int, list[str]]:
    """Return the number of ``hvroc`` commands in ``path`` and one message per bad one."""
    count, problems = 0, []
    name = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
    for number, line in shell_lines(path.read_text(encoding='utf-8')):
        try:
            commands = hvroc_commands(line)
        except ValueError as error:  # unbalanced quotes
            problems.append(f'{name}:{number}: cannot split {line.strip()!r}: {error}')
            continue
        for words in commands:
            if is_placeholder(words):
                continue
            count += 1
            if (problem := parse_problem(parser, words)) is not None:
                problems.append(f'{name}:{number}: hvroc {shlex.join(words)}\n    {problem}')
    return count, problems


@pytest.fixture(scope='module')
def parser() -> argparse.ArgumentParser:
    return docs_parser()


def test_the_guide_builds_with_warnings_as_errors(tmp_path):
    result = subprocess.run(
        [sys.executable, '-m', 'sphinx', '-W', '--keep-going', '-q', '-b', 'html',
         str(DOCS), str(tmp_path / 'html')],
        capture_output=True, text=True, cwd=ROOT, timeout=300,
    )
    assert result.returncode == 0, f'sphinx-build failed:\n{result.stderr}{result.stdout}'
    cli = (tmp_path / 'html' / 'cli.html').read_text(encoding='utf-8')
    # The reference is generated from the parsers: every subcommand has its section.
    for command in build_parser()._subparsers._group_actions[0].choices:
        assert f'id="hvroc-{command}"' in cli, f'cli.html has no section for hvroc {command}'


@pytest.mark.parametrize('path', DOC_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_hvroc_command_line_parses(path, parser):
    _, problems = check_file(path, parser)
    assert not problems, 'command lines the parser refuses:\n' + '\n'.join(problems)


def test_the_pages_that_must_show_commands_show_them(parser):
    counts = {path.name: check_file(path, parser)[0] for path in DOC_FILES}
    # The README's tour, and a whole lab day: preflight, parity, the study, resuming.
    assert counts['README.md'] >= 3
    lab_day = [words for _, line in shell_lines((DOCS / 'lab_day.md').read_text('utf-8'))
               for words in hvroc_commands(line)]
    verbs = [words[0] for words in lab_day]
    assert {'preflight', 'session', 'parity', 'study'} <= set(verbs), verbs
    studies = [words for words in lab_day if words[0] == 'study']
    assert any('--robot-driver' in w and '--display' in w for w in studies), studies
    assert verbs.count('study') >= 2, 'the lab day shows resuming as the same command again'


def test_the_checker_names_file_and_line_of_a_bad_command(tmp_path, parser):
    page = tmp_path / 'bad.md'
    page.write_text(
        '# A page\n'
        '\n'
        '```bash\n'
        '.venv/bin/hvroc graph --sim-human\n'
        'hvroc study --participant P07 --out /tmp/x \\\n'
        '    --no-such-flag\n'
        'cd /tmp && hvroc session --participant P07 --condition human --trials many --out /tmp/x\n'
        'hvroc questionnaire ...\n'
        '```\n'
        '\n'
        '```text\n'
        'hvroc session: sub-P07/ses-01/run-01 human lockstep: ok\n'
        '```\n',
        encoding='utf-8',
    )
    count, problems = check_file(page, parser)
    assert count == 3  # the placeholder and the output line are not commands
    assert len(problems) == 2, problems
    assert problems[0].startswith(f'{page}:5: hvroc study'), problems[0]
    assert 'unrecognized arguments: --no-such-flag' in problems[0]
    assert problems[1].startswith(f'{page}:7: hvroc session'), problems[1]
    assert "--trials: expected an integer, got 'many'" in problems[1]


def test_a_missing_required_option_and_an_unknown_command_fail(parser):
    assert 'required' in parse_problem(parser, ['study', '--participant', 'P07'])
    assert 'invalid choice' in parse_problem(parser, ['studdy', '--out', '/tmp/x'])
    assert parse_problem(parser, ['--help']) is None


def test_the_sample_parameter_file_of_the_lab_day_loads(tmp_path):
    from hvroc_ros.run.params_file import load_params_file

    text = (DOCS / 'lab_day.md').read_text(encoding='utf-8')
    blocks = re.findall(r'```yaml\n(.*?)```', text, flags=re.DOTALL)
    samples = [block for block in blocks if 'ros__parameters' in block]
    assert samples, 'lab_day.md shows no sample parameter file'
    for index, block in enumerate(samples):
        path = tmp_path / f'sample_{index}.yaml'
        path.write_text(block, encoding='utf-8')
        load_params_file(path)  # raises ParamsFileError naming the parameter
