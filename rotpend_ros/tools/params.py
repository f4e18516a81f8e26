"""params: every parameter of the schema, with description, unit, range, default and value.

    params                          # every key of every plant and actuator type
    params --config config/furuta.yaml   # the keys that apply to that rig, with resolved values
    params --markdown               # the README's parameter table

The schema (core/config.py and the dataclasses it registers) is the one home of every
default; a shipped YAML carries only what describes its rig or is tuned for it.
"""
from __future__ import annotations

import argparse
import json
import sys
from typing import Any, Sequence

from rotpend_ros.core.config import RigConfig, schema_catalogue
from rotpend_ros.core.schema import ConfigError, ParamSpec


def _value(value: Any) -> str:
    return json.dumps(value) if isinstance(value, (bool, list, str)) else repr(value)


def _unit(s: ParamSpec) -> str:
    return s.unit or '-'


def _range(s: ParamSpec) -> str:
    if s.choices:
        return ', '.join(s.choices)
    if s.low is None and s.high is None:
        return '-'
    return f'{s.low} .. {s.high}'


def markdown_table() -> str:
    """The README table: one row per key (per variant where a plant type has its own)."""
    lines = ['| key | applies to | default | unit | range | description |',
             '|---|---|---|---|---|---|']
    for s, applies in schema_catalogue():
        cells = [f'`{s.name}`', ', '.join(applies) or 'all', f'`{_value(s.default)}`',
                 _unit(s), _range(s), s.description.replace('|', '\\|')]
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


def text_listing(cfg: RigConfig | None) -> str:
    """Plain text: with a config its keys and resolved values, else the whole catalogue."""
    out = []
    if cfg is None:
        rows = [(s, applies, None) for s, applies in schema_catalogue()]
    else:
        resolved = cfg.resolved_values()
        rows = [(s, (), resolved[s.name]) for s in cfg.specs]
    for s, applies, value in rows:
        head = s.name if value is None else f'{s.name} = {_value(value)}'
        where = f' [{", ".join(applies)}]' if applies else ''
        out.append(f'{head}{where}\n    {s.description}\n    default {_value(s.default)}, '
                   f'unit {_unit(s)}, range {_range(s)}'
                   + (', read-only at run time' if s.read_only else ', settable at run time'))
    return '\n'.join(out) + '\n'


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (ros2 run rotpend_ros params)."""
    ap = argparse.ArgumentParser(prog='params', description=__doc__.split('\n')[0])
    ap.add_argument('--config', action='append',
                    help='a rig params file: show its resolved values; again to layer another '
                    'on it (e.g. the hardware file <rig>_rig.yaml), later keys winning')
    ap.add_argument('--markdown', action='store_true', help='the README table instead')
    args = ap.parse_args(argv)
    if args.markdown:
        sys.stdout.write(markdown_table())
        return 0
    try:
        cfg = RigConfig.from_files(args.config) if args.config else None
    except (ConfigError, OSError) as err:
        print(f'params: {err}', file=sys.stderr)
        return 1
    sys.stdout.write(text_listing(cfg))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
