# Copyright 2026 The twbmr_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.


"""Sphinx directives that render the generated tables (see twbmr_tables)."""

import os

from docutils import nodes
from docutils.parsers.rst import directives
from sphinx.util.docutils import SphinxDirective

import twbmr_tables


def _cell(text, literal=False):
    entry = nodes.entry()
    entry += nodes.paragraph('', '', nodes.literal(text=text) if literal else nodes.Text(text))
    return entry


def _table(header, rows):
    """Return a docutils table of strings; the first column is code."""
    table = nodes.table()
    group = nodes.tgroup(cols=len(header))
    table += group
    group += [nodes.colspec(colwidth=1) for _ in header]
    head = nodes.thead()
    group += head
    row = nodes.row()
    row += [_cell(text) for text in header]
    head += row
    body = nodes.tbody()
    group += body
    for cells in rows:
        row = nodes.row()
        row += [_cell(text, literal=i == 0) for i, text in enumerate(cells)]
        body += row
    return table


class ParameterTable(SphinxDirective):
    """``parameter-table GROUP``: every parameter of a group, from its Spec."""

    required_arguments = 1

    def run(self):
        """Return the table, or raise an error naming the known groups."""
        try:
            rows = twbmr_tables.parameter_rows(self.arguments[0])
        except KeyError as err:
            raise self.error(str(err.args[0]))
        return [_table(twbmr_tables.PARAMETER_HEADER, rows)]


class BenchmarkTable(SphinxDirective):
    """``benchmark-table FILE`` (``:figures: PREFIX ...``): figures of a benchmark --json file."""

    required_arguments = 1
    option_spec = {'figures': directives.unchanged, 'conditions': directives.flag}

    def run(self):
        """Return the conditions and the table of the selected figures."""
        relative, path = self.env.relfn2path(self.arguments[0], self.env.docname)
        self.env.note_dependency(relative)
        if not os.path.exists(path):
            raise self.error(f'no such benchmark file: {relative} (make docs-benchmark)')
        try:
            document = twbmr_tables.read_benchmark(path)
        except ValueError as err:
            raise self.error(str(err))
        prefixes = self.options.get('figures', '').split()
        rows = twbmr_tables.benchmark_rows(document, prefixes)
        if not rows:
            raise self.error(f'{relative} has no figure starting with {" or ".join(prefixes)}')
        result = []
        if 'conditions' in self.options:
            result.append(nodes.paragraph(text=twbmr_tables.benchmark_conditions(document)))
        return result + [_table(twbmr_tables.BENCHMARK_HEADER, rows)]


class IdentificationTable(SphinxDirective):
    """``identification-table FILE`` (``:variants:``): one run's truth, estimates, errors."""

    required_arguments = 1
    option_spec = {'variants': directives.flag}

    def run(self):
        """Return the run's conditions and its table, or the model variants' table."""
        relative, path = self.env.relfn2path(self.arguments[0], self.env.docname)
        self.env.note_dependency(relative)
        if not os.path.exists(path):
            raise self.error(f'no such identification run: {relative} (make docs-figures)')
        try:
            if 'variants' in self.options:
                return [_table(*twbmr_tables.variant_rows(path))]
            rows = twbmr_tables.identification_rows(path)
            conditions = twbmr_tables.identification_conditions(path)
        except (ValueError, KeyError) as err:
            raise self.error(str(err))
        return [nodes.paragraph(text=conditions),
                _table(twbmr_tables.IDENTIFICATION_HEADER, rows)]


def setup(app):
    """Register the directives."""
    app.add_directive('parameter-table', ParameterTable)
    app.add_directive('benchmark-table', BenchmarkTable)
    app.add_directive('identification-table', IdentificationTable)
    return {'parallel_read_safe': True, 'parallel_write_safe': True}
