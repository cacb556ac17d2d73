"""Which options of the user-facing commands no test passes on a command line.

The commands and their parsers are the reference page's list (``qg_reference.COMMANDS``). An
option of command C counts as passed when a test source under tests/ that drives C holds it
on a command line:

- *drives C*: a top-level definition of a test source (a test, a fixture, a helper, a
  constant) drives C when it, or a definition it uses (by name, its parameters included: a
  fixture; in its own file or in a helper module of tests/ it imports), names C's module (an
  import, ``from qg_tuner import cli`` then ``cli.run``, or the dotted name in a string:
  ``-m qg_tuner.cli``) or its script (a string holding ``run_stack.py``); the options it and
  what it uses hold count for C (a definition that runs two commands counts its options for
  both: which argv goes where is not read);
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
from functools import lru_cache
from pathlib import Path
from typing import Dict, Iterable, Iterator, List, Mapping, Set, Tuple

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


def _bindings(tree: ast.Module, module: str) -> Dict[str, str]:
    """Each name the module binds at its top -> what it stands for, dotted: ``cli`` ->
    ``qg_tuner.cli`` (``from qg_tuner import cli``), ``main`` -> ``qg_tuner.learn_cli.main``,
    a function or constant of its own -> ``<module>.<name>``."""
    found: Dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                found[a.asname or a.name.split('.')[0]] = a.name if a.asname else a.name.split('.')[0]
        elif isinstance(node, ast.ImportFrom) and node.module:
            for a in node.names:
                found[a.asname or a.name] = f'{node.module}.{a.name}'
    for node in tree.body:
        for name in _defined(node):
            found[name] = f'{module}.{name}'
    return found


def _defined(node: ast.stmt) -> List[str]:
    if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
        return [node.name]
    targets = node.targets if isinstance(node, ast.Assign) else (
        [node.target] if isinstance(node, (ast.AnnAssign, ast.AugAssign)) else [])
    return [n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name)]


def _used(node: ast.AST) -> Set[str]:
    """The names ``node`` uses, its parameters too (a pytest fixture is named by them)."""
    names = {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}
    names |= {a.arg for n in ast.walk(node) if isinstance(n, ast.arguments)
              for a in n.posonlyargs + n.args + n.kwonlyargs}
    return names


class _Unit:
    """A top-level definition of a test source (function, class, constant): what it says on
    command lines, the modules it names, the definitions it uses."""

    def __init__(self, node: ast.AST, bindings: Mapping[str, str]) -> None:
        self.strings = list(command_line_strings(node))
        used = _used(node)
        self.names = {bindings[n] for n in used if n in bindings}
        self.names |= {f'{bindings[n.value.id]}.{n.attr}' for n in ast.walk(node)
                       if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name)
                       and n.value.id in bindings}


def _units(sources: Mapping[str, str]) -> Dict[str, _Unit]:
    """Every top-level definition of ``sources`` by ``<module>.<name>`` (module: the file's
    stem, as the tests import it); a file's other top-level code as ``<module>.``."""
    units: Dict[str, _Unit] = {}
    for path, text in sources.items():
        tree = ast.parse(text)
        module = Path(path).stem
        bindings = _bindings(tree, module)
        rest = []
        for node in tree.body:
            names = _defined(node)
            if isinstance(node, (ast.Import, ast.ImportFrom)) or _is_docstring(node):
                continue
            if not names:
                rest.append(node)
            for name in names:
                units[f'{module}.{name}'] = _Unit(node, bindings)
        units[f'{module}.'] = _Unit(ast.Module(body=rest, type_ignores=[]), bindings)
    return units


def _closure(start: str, units: Mapping[str, _Unit]) -> Set[str]:
    """``start`` and every definition of the sources it uses, and they use, ..."""
    seen, todo = {start}, [start]
    while todo:
        for name in units[todo.pop()].names:
            if name in units and name not in seen:
                seen.add(name)
                todo.append(name)
    return seen


@lru_cache(maxsize=4)
def _walked(sources: Tuple[Tuple[str, str], ...]):
    """The definitions of ``sources``, what each uses, the tokens it and they hold (once per
    set of sources: a walk of tests/ parses a hundred files)."""
    units = _units(dict(sources))
    closures = {name: _closure(name, units) for name in units}
    passed = {name: tokens(unit.strings) for name, unit in units.items()}
    reached = {name: set().union(*(passed[u] for u in closure)) for name, closure in closures.items()}
    return units, closures, reached


def _names_command(unit: _Unit, handles_of: Set[str]) -> bool:
    return any(n == h or n.startswith(h + '.') for n in unit.names for h in handles_of) or \
        any(h in s for h in handles_of for s in unit.strings)


def uncovered_options(parsers: Mapping[str, argparse.ArgumentParser],
                      targets: Mapping[str, str],
                      sources: Mapping[str, str]) -> Dict[str, List[str]]:
    """command -> its options (each by its first string) that no test passes to it on a
    command line (any of its aliases).

    ``parsers``: command -> its parser; ``targets``: command -> ``module:function``;
    ``sources``: a test file's path (``unit/recordings.py``: its stem is what others import)
    -> its text."""
    units, closures, reached = _walked(tuple(sorted(sources.items())))
    missing: Dict[str, List[str]] = {}
    for command, parser in parsers.items():
        names = handles(command, targets[command])
        naming = {name for name, unit in units.items() if _names_command(unit, names)}
        covered: Set[str] = set()
        for name, closure in closures.items():
            if not closure.isdisjoint(naming):
                covered |= reached[name]
        left = [strings[0] for strings in user_options(parser) if not covered & set(strings)]
        if left:
            missing[command] = left
    return missing


# The walker's own test: the options of its fake sources and the one it adds are no test's.
NOT_A_SOURCE = ('unit/test_option_coverage.py',)


def source_texts(root: Path = TESTS) -> Dict[str, str]:
    """Every .py file under ``root`` (but NOT_A_SOURCE), by its path under it."""
    return {name: p.read_text() for p in sorted(root.rglob('*.py'))
            if (name := str(p.relative_to(root))) not in NOT_A_SOURCE}
