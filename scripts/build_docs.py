#!/usr/bin/env python3
"""Build the documentation site into docs/_build/html, warnings as errors.

Usage: python scripts/build_docs.py [--out DIR] [sphinx-build arguments]

It sets up what it needs by itself first, as every entry point does (``qg_env.ensure()``:
venv, wheels, colcon build), then the pinned tools of ``requirements/docs.txt`` (Sphinx, the
Furo theme, MyST), and runs ``sphinx-build -W --keep-going`` in the workspace's environment,
so that the reference pages import the qg packages (and rclpy) they are generated from.
"""
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import qg_env  # noqa: E402

DOCS = os.path.join(qg_env.REPO, 'docs')
DEFAULT_OUT = os.path.join(DOCS, '_build', 'html')


def sphinx_command(out, extra=()):
    """The sphinx-build command line: the HTML site of docs/ into ``out``, warnings as errors,
    every page read afresh (``-E``: the reference pages follow the code, which Sphinx does not
    watch), on every core (``-j auto``: the project's extensions are parallel-safe)."""
    doctrees = os.path.join(os.path.dirname(os.path.abspath(out)), 'doctrees')
    return [sys.executable, '-m', 'sphinx', '-W', '--keep-going', '-E', '-q', '-j', 'auto',
            '-b', 'html', '-d', doctrees, DOCS, out] + list(extra)


if __name__ == '__main__':
    qg_env.ensure()
    qg_env.ensure_extra_requirements('docs.txt')
    args = sys.argv[1:]
    out = DEFAULT_OUT
    if args[:1] == ['--out']:
        if len(args) < 2:
            sys.stderr.write('error: --out needs a folder\n')
            sys.exit(2)
        out, args = os.path.abspath(args[1]), args[2:]
    code = subprocess.call(sphinx_command(out, args))
    if code == 0:
        print('site: %s' % os.path.join(out, 'index.html'))
    sys.exit(code)
