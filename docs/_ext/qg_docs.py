"""Reference pages generated from the code, for the site's Markdown (MyST) pages.

Directives (each renders Markdown from the code and parses it in place):

``{qg-parameters} MODULE.TABLE``
    a node's parameters from its ``ParameterSpec`` table (``qg_common.parameters.reference_table``);
    option ``:scenario-file:`` puts the ``scenario_file`` parameter every node has first.
``{qg-topics}`` / ``{qg-services}``
    the graph's topics and services: names from the code's constants, types checked against
    the ``qg_msgs`` interface files.
``{qg-interfaces}``
    every ``.msg`` and ``.srv`` file of ``src/qg_msgs``, as written.
``{qg-options} MODULE:FUNCTION``
    a command's options from its argparse parser (``FUNCTION`` returns the parser, or parses
    the command line: then the parser it builds is captured).
``{qg-json-keys} NAME``
    the keys of a JSON summary, read from the code that writes it (``JSON_SUMMARIES``).
``{qg-run} summary|reversals|provenance|headline|methods``
    the tables of one run of the main job from its JSON (option ``:data: NAME``:
    ``docs/results/data/NAME.json``, default ``main_job``; written by
    ``scripts/record_results.py``), with its provenance;
    ``learning-steps|learning-rounds|learning-sweep`` with ``:data: learning``: the learning
    study's tables (``scripts/learning_study.py``, recorded by ``scripts/record_results.py
    --study``).

A name in the code without its description in ``qg_reference``, or a description of a name the
code does not have, is a build error (a warning, and ``-W`` fails the build).
"""

from __future__ import annotations

import json
from typing import Sequence

from docutils import nodes
from docutils.parsers.rst import directives
from docutils.statemachine import StringList
from qg_reference import (
    RUNS,
    command_parser,
    interface_files,
    json_keys_markdown,
    json_problems,
    learning_rounds,
    learning_steps,
    learning_sweep,
    main_job_headline_markdown,
    main_job_methods,
    main_job_reversals,
    main_job_summary,
    no_html,
    options_markdown,
    provenance_markdown,
    resolve,
    services_markdown,
    topic_problems,
    topics_markdown,
)
from sphinx.util.docutils import SphinxDirective

# -- directives --------------------------------------------------------------------------------------

class _MarkdownDirective(SphinxDirective):
    """Renders ``markdown()`` lines in place (MyST parses them)."""

    has_content = False

    def markdown(self) -> Sequence[str]:
        raise NotImplementedError

    def problems(self) -> Sequence[str]:
        return ()

    def run(self):
        for problem in self.problems():
            self.state.document.reporter.warning(problem, line=self.lineno)
        container = nodes.container()
        self.state.nested_parse(StringList(list(self.markdown()), source=self.get_source_info()[0]),
                                self.content_offset, container)
        return container.children


class ParametersDirective(_MarkdownDirective):
    required_arguments = 1
    option_spec = {'scenario-file': directives.flag}

    def markdown(self):
        from qg_common.parameters import SCENARIO_FILE, reference_table
        specs = list(resolve(self.arguments[0]))
        if 'scenario-file' in self.options:
            specs = [SCENARIO_FILE] + specs
        rows = reference_table(specs).splitlines()
        return [no_html(row) for row in rows]


class TopicsDirective(_MarkdownDirective):
    def problems(self):
        return topic_problems()

    def markdown(self):
        return topics_markdown()


class ServicesDirective(_MarkdownDirective):
    def markdown(self):
        return services_markdown()


class InterfacesDirective(_MarkdownDirective):
    def markdown(self):
        lines = []
        for path in interface_files():
            kind = path.suffix.lstrip('.')
            lines += [f'### `qg_msgs/{kind}/{path.stem}`', '', '```text', path.read_text().rstrip(),
                      '```', '']
        return lines


class OptionsDirective(_MarkdownDirective):
    required_arguments = 1

    def markdown(self):
        return options_markdown(command_parser(self.arguments[0]))


class JsonKeysDirective(_MarkdownDirective):
    required_arguments = 1

    def problems(self):
        return json_problems(self.arguments[0])

    def markdown(self):
        return json_keys_markdown(self.arguments[0])


class RunDirective(_MarkdownDirective):
    """``{qg-run} TABLE`` of ``:data: NAME`` (main_job); the module docstring's tables."""

    required_arguments = 1
    option_spec = {'data': directives.unchanged}

    def markdown(self):
        path = RUNS / f'{self.options.get("data", "main_job")}.json'
        self.env.note_dependency(str(path))
        data = json.loads(path.read_text())
        return {'summary': main_job_summary, 'reversals': main_job_reversals,
                'provenance': provenance_markdown, 'methods': main_job_methods,
                'headline': main_job_headline_markdown, 'learning-steps': learning_steps,
                'learning-rounds': learning_rounds,
                'learning-sweep': learning_sweep}[self.arguments[0]](data)


def setup(app):
    app.add_directive('qg-parameters', ParametersDirective)
    app.add_directive('qg-topics', TopicsDirective)
    app.add_directive('qg-services', ServicesDirective)
    app.add_directive('qg-interfaces', InterfacesDirective)
    app.add_directive('qg-options', OptionsDirective)
    app.add_directive('qg-json-keys', JsonKeysDirective)
    app.add_directive('qg-run', RunDirective)
    return {'parallel_read_safe': True, 'parallel_write_safe': True}
