"""Which options of the user-facing commands no test passes on a command line.

The commands and their parsers are the reference page's list (``qg_reference.COMMANDS``). An
option of command C counts as passed when a test source under tests/ that drives C holds it
on a command line:

- *drives C*: the file names C's module (an import of it, ``from qg_tuner import cli``, or the
  module's dotted name in a string: ``-m qg_tuner.cli``) or its script (a string holding
  ``run_stack.py``), or imports a helper module of tests/ that drives C; the helpers such a
  file imports count with it (their option lists end on its command lines);
- *on a command line*: a token of a string constant of the code (split at white space and at
  ``=``, so ``'--cycles 2'`` and ``'--out=x'`` count, and the parts of an f-string) that is the
  option. Not counted: docstrings, comments (not in the AST), an ``assert``'s message, a
  string compared (``'--x' in out`` reads output, it passes nothing; a call inside a
  comparison, ``assert tune(['--x']) == 0``, does pass it), and what is only said: the
  arguments of ``print``, ``pytest.fail``/``skip``/``xfail``, ``warnings.warn`` and the
  keywords ``reason``/``match``.

Only the options with an option string (positionals are always passed), an option with its
aliases as one (``--inertia``, ``--inertia-kgm2``: one dest); ``-h``/``--help`` is
argparse's own and not counted (test_docs_reference checks each parser builds its help's
table); no command has a ``--version``.
"""

from __future__ import annotations

import argparse
import ast
from pathlib import Path
from typing import Dict, Iterable, Iterator, List, Mapping, Set

TESTS = Path(__file__).resolve().parent
HELP = {'-h', '--help'}
SAID = {'print', 'fail', 'skip', 'xfail', 'warn', 'importorskip'}       # calls that only say
SAID_KEYWORDS = {'reason', 'match'}


def user_options(parser: argparse.ArgumentParser) -> List[List[str]]:
    """The options of ``parser`` a user types, each as its option strings (an alias such as
    ``--inertia-kgm2`` of ``--inertia`` is the same option: one dest); no positionals, no
    --help."""
    return [list(action.option_strings) for action in parser._actions
            if action.option_strings and not HELP & set(action.option_strings)]


def handles(command: str, target: str) -> Set[str]:
    """What names ``command`` in a test: its module's dotted name, its script's file name."""
    module = target.partition(':')[0]
    names = {module}
    if command.endswith('.py'):
        names.add(Path(command).name)
    return names


def _is_docstring(node: ast.AST) -> bool:
    return isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) \
        and isinstance(node.value.value, str)


def _call_name(node: ast.Call) -> str:
    func = node.func
    return func.attr if isinstance(func, ast.Attribute) else getattr(func, 'id', '')


def command_line_strings(tree: ast.AST) -> Iterator[str]:
    """The string constants of ``tree`` that may be on a command line (see the module)."""
    def walk(node: ast.AST) -> Iterator[str]:
        if _is_docstring(node):
            return
        if isinstance(node, ast.Assert):            # its checks run, its message is only said
            yield from walk(node.test)
            return
        if isinstance(node, ast.Compare):           # '--x' in out reads output: not passed
            for operand in [node.left, *node.comparators]:
                if not (isinstance(operand, ast.Constant) and isinstance(operand.value, str)):
                    yield from walk(operand)
            return
        if isinstance(node, ast.Call) and _call_name(node) in SAID:
            return
        if isinstance(node, ast.keyword) and node.arg in SAID_KEYWORDS:
            return
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            yield node.value
        for child in ast.iter_child_nodes(node):
            yield from walk(child)
    yield from walk(tree)


def tokens(strings: Iterable[str]) -> Set[str]:
    return {part for s in strings for word in s.split() for part in (word, word.split('=')[0])}


def imported_modules(tree: ast.AST) -> Set[str]:
    """Every module ``tree`` imports, and each ``package.name`` of ``from package import name``."""
    found: Set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
            found.update(f'{node.module}.{a.name}' for a in node.names)
    return found


def _helpers_of(files: Set[str], trees: Mapping[str, ast.AST],
                imports: Mapping[str, Set[str]]) -> Set[str]:
    """The modules of tests/ that ``files`` import, and those they import, ...: the options a
    helper holds (foreign_recordings.DRIVE_SCOPE_OPTIONS) are on its importers' command lines."""
    by_stem = {Path(f).stem: f for f in trees}
    found: Set[str] = set()
    todo = set(files)
    while todo:
        f = todo.pop()
        for stem in imports[f] & by_stem.keys():
            if by_stem[stem] not in found:
                found.add(by_stem[stem])
                todo.add(by_stem[stem])
    return found


def uncovered_options(parsers: Mapping[str, argparse.ArgumentParser],
                      targets: Mapping[str, str],
                      sources: Mapping[str, str]) -> Dict[str, List[str]]:
    """command -> its options (each by its first string) that no source driving it passes on
    a command line (any of its aliases).

    ``parsers``: command -> its parser; ``targets``: command -> ``module:function``;
    ``sources``: a test file's path (``unit/recordings.py``: its stem is what others import)
    -> its text."""
    trees = {name: ast.parse(text) for name, text in sources.items()}
    imports = {name: imported_modules(tree) for name, tree in trees.items()}
    said = {name: list(command_line_strings(tree)) for name, tree in trees.items()}
    passed = {name: tokens(said[name]) for name in trees}
    missing: Dict[str, List[str]] = {}
    for command, parser in parsers.items():
        names = handles(command, targets[command])
        drivers = {f for f in trees if names & imports[f]
                   or any(n in s for n in names for s in said[f])}
        grown = True
        while grown:                    # a file that imports a helper of tests/ driving C
            stems = {Path(d).stem for d in drivers}
            more = {f for f in trees if f not in drivers and imports[f] & stems}
            drivers |= more
            grown = bool(more)
        helpers = _helpers_of(drivers, trees, imports)
        covered = set().union(*(passed[f] for f in drivers | helpers)) if drivers else set()
        left = [strings[0] for strings in user_options(parser) if not covered & set(strings)]
        if left:
            missing[command] = left
    return missing


# The walker's own test: its list of the options not yet passed names them all.
NOT_A_SOURCE = ('unit/test_option_coverage.py',)


def source_texts(root: Path = TESTS) -> Dict[str, str]:
    """Every .py file under ``root`` (but NOT_A_SOURCE), by its path under it."""
    return {name: p.read_text() for p in sorted(root.rglob('*.py'))
            if (name := str(p.relative_to(root))) not in NOT_A_SOURCE}
