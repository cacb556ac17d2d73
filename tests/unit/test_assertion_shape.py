"""No test keeps a check in an assertion's message: ``assert code == 0, err and 'x' in out``
runs ``'x' in out`` only to print it when the assertion already failed (issue 32)."""

from __future__ import annotations

import ast
from pathlib import Path
from typing import List

TESTS = Path(__file__).resolve().parents[1]


def checks_in_messages(source: str) -> List[int]:
    """The lines of the asserts of ``source`` whose message holds a comparison or and/or: a
    check that never decides anything (a message names values; it does not test them)."""
    return [node.lineno for node in ast.walk(ast.parse(source))
            if isinstance(node, ast.Assert) and node.msg is not None
            and any(isinstance(n, (ast.Compare, ast.BoolOp)) for n in ast.walk(node.msg))]


def test_no_assertion_of_the_suite_checks_in_its_message():
    found = {str(p.relative_to(TESTS)): lines for p in sorted(TESTS.rglob('*.py'))
             if (lines := checks_in_messages(p.read_text()))}
    assert found == {}


def test_a_check_in_a_message_is_found():
    assert checks_in_messages("assert code == 0, err and 'x' in out\n") == [1]
    assert checks_in_messages("assert code == 0, (name, out == '')\n") == [1]
    assert checks_in_messages("assert code == 0, err\nassert 'x' in out, out\n") == []
