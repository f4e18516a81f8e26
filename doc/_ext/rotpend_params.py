"""Sphinx extension: the parameter table of the docs, generated from the core schema.

At ``builder-inited`` it writes ``doc/_generated/parameters_table.md`` from
``rotpend_ros.core.config.schema_catalogue()`` (every parameter of every plant and actuator
type, in schema order; a key whose default or range differs by type has a row per variant),
which ``parameters.md`` includes.  Nothing in the table is typed by hand.
"""
from __future__ import annotations

import json
import pathlib
from typing import Any

GENERATED = pathlib.Path(__file__).resolve().parents[1] / '_generated'
TABLE = GENERATED / 'parameters_table.md'


def _value(value: Any) -> str:
    return json.dumps(value) if isinstance(value, (bool, list, str)) else repr(value)


def _cell(text: str) -> str:
    return text.replace('|', '\\|')


def _range(spec) -> str:
    if spec.choices:
        return ', '.join(spec.choices)
    if spec.low is None and spec.high is None:
        return '-'
    text = f'{spec.low} .. {spec.high}'
    return f'{text} (length {spec.length})' if spec.length is not None else text


def parameters_markdown() -> str:
    """The table: key, applies to, type, default, unit, range, read-only, description."""
    from rotpend_ros.core.config import schema_catalogue
    from rotpend_ros.core.schema import type_name
    lines = ['| key | applies to | type | default | unit | range | read-only | description |',
             '|---|---|---|---|---|---|---|---|']
    for spec, applies in schema_catalogue():
        cells = [f'`{spec.name}`', ', '.join(applies) or 'all', type_name(spec.default),
                 f'`{_value(spec.default)}`', spec.unit or '-', _range(spec),
                 'yes' if spec.read_only else 'no', spec.description]
        lines.append('| ' + ' | '.join(_cell(c) for c in cells) + ' |')
    return '\n'.join(lines) + '\n'


def write_table(app=None) -> pathlib.Path:
    """Write the table (only when it changed, so an incremental build stays incremental)."""
    GENERATED.mkdir(exist_ok=True)
    text = parameters_markdown()
    if not TABLE.exists() or TABLE.read_text() != text:
        TABLE.write_text(text)
    return TABLE


def setup(app):
    app.connect('builder-inited', write_table)
    return {'version': '1', 'parallel_read_safe': True, 'parallel_write_safe': True}
