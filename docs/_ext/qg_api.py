"""The API pages: one page per package, an ``automodule`` of each of its modules.

Written at the start of every build into ``reference/api/`` (not committed), from the modules
found under ``src/<package>/<package>/``: a new module has its page section without an edit.
Each module's members are its ``__all__`` (autodoc's rule), documented from their docstrings;
a name a module only re-exports (a facade kept where a module was split, e.g.
``qg_common.scenario`` for ``scenario_types``) is documented where it is defined, once.

The docstrings are written to be read as plain text (``pydoc``, an editor), most of them valid
reStructuredText too. One that is not (``|e|`` for a magnitude, an indented formula after a
line) is shown as written, preformatted, instead of being rendered wrongly: each docstring is
parsed once on its own, and any docutils warning sends it to the preformatted form.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Dict, List

REPO = Path(__file__).resolve().parents[2]
API = REPO / 'docs' / 'reference' / 'api'

# The packages in the order of their dependencies, with one line each (their package.xml's).
PACKAGES = ('qg_common', 'qg_plant_sim', 'qg_mujoco', 'qg_controller', 'qg_recording', 'qg_tuner',
            'qg_stack', 'qg_bench')


def package_modules(package: str) -> List[str]:
    """The modules of ``package`` (its ``__init__`` first), as dotted names."""
    folder = REPO / 'src' / package / package
    names = sorted(p.stem for p in folder.glob('*.py') if p.stem != '__init__')
    return [package] + [f'{package}.{name}' for name in names]


def reexported_names(module: str) -> List[str]:
    """The names of ``module``'s ``__all__`` defined in another module (a class or function
    whose ``__module__`` is not ``module``): documented there, not twice."""
    import importlib
    mod = importlib.import_module(module)
    return sorted(name for name in getattr(mod, '__all__', ())
                  if getattr(getattr(mod, name, None), '__module__', module) not in (module, None)
                  and callable(getattr(mod, name, None)))


def package_description(package: str) -> str:
    import xml.etree.ElementTree as ElementTree
    root = ElementTree.parse(REPO / 'src' / package / 'package.xml').getroot()
    return ' '.join((root.findtext('description') or '').split())


def api_pages() -> Dict[Path, str]:
    pages = {}
    index = ['API', '===', '', 'Generated from the docstrings of each package (its modules\' '
             '``__all__``).', '', '.. toctree::', '   :maxdepth: 1', '']
    for package in PACKAGES:
        index.append(f'   {package}')
        title = f'``{package}``'
        lines = [title, '=' * len(title), '', package_description(package), '']
        for module in package_modules(package):
            heading = f'``{module}``'
            lines += [heading, '-' * len(heading), '', f'.. automodule:: {module}']
            elsewhere = reexported_names(module)
            if elsewhere:
                lines.append(f'   :exclude-members: {", ".join(elsewhere)}')
            lines.append('')
        pages[API / f'{package}.rst'] = '\n'.join(lines)
    pages[API / 'index.rst'] = '\n'.join(index) + '\n'
    return pages


def write_api_pages(app=None) -> None:
    API.mkdir(parents=True, exist_ok=True)
    for path, text in api_pages().items():
        if not path.is_file() or path.read_text() != text:     # unchanged: not rebuilt
            path.write_text(text)


# docutils alone does not know Sphinx's roles (:class:, :meth: ...): not a fault of the text.
_SPHINX_ONLY = ('Unknown interpreted text role', 'No role entry', 'Trying "')


def is_clean_rest(text: str, env=None) -> bool:
    """Whether ``text`` parses as reStructuredText without a warning (Sphinx's roles aside)."""
    from docutils import nodes
    from docutils.core import publish_doctree
    stream = io.StringIO()
    doctree = publish_doctree(text, settings_overrides={
        'report_level': 2, 'halt_level': 5, 'warning_stream': stream,
        'file_insertion_enabled': False, 'raw_enabled': False, 'env': env})
    messages = [m.astext() for m in doctree.findall(nodes.system_message) if m['level'] >= 2]
    messages += [line for line in stream.getvalue().splitlines() if '(WARNING/' in line
                 or '(ERROR/' in line or '(SEVERE/' in line]
    return all(any(mark in m for mark in _SPHINX_ONLY) for m in messages)


def as_written(app, what, name, obj, options, lines: List[str]) -> None:
    """autodoc-process-docstring: a docstring that is not clean reST, preformatted."""
    if lines and not is_clean_rest('\n'.join(lines), app.env):
        lines[:] = ['::', ''] + ['   ' + line for line in lines] + ['']


def setup(app):
    app.connect('builder-inited', write_api_pages)
    app.connect('autodoc-process-docstring', as_written)
    return {'parallel_read_safe': True, 'parallel_write_safe': True}
