"""The identified YAML: the base config with the fitted values replaced and commented.

The base file is edited line by line (not re-dumped) so its comments, order and every other
key survive; each replaced value carries its 95 % interval and the recordings it came from.
The result is validated by :class:`RigConfig` (the schema every node uses) before it is moved
into place: a file that would not load is never written.
"""
from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

from rotpend_ros.core.config import RigConfig
from rotpend_ros.core.identification.fit import IdentificationResult
from rotpend_ros.core.identification.recorded import IdentificationError
from rotpend_ros.core.schema import ConfigError

_KEY_LINE = re.compile(r'^(?P<indent>\s*)(?P<key>[A-Za-z_][\w]*):(?P<rest>.*)$')


def yaml_float(value: float) -> str:
    """A float as YAML 1.1 (PyYAML) reads back as a float: '1e-05' would be a string."""
    text = f'{value:.8g}'
    mantissa, _, exponent = text.partition('e')
    if '.' not in mantissa:
        mantissa += '.0'
    return mantissa + ('e' + exponent if exponent else '')


def _comment(result: IdentificationResult, key: str) -> str:
    e = result.physical[key]
    if e.status == 'measured':
        return f'# measured, given to the identification (base {yaml_float(e.nominal)})'
    return (f'# identified: 95 % interval [{yaml_float(e.low)}, {yaml_float(e.high)}] '
            f'from {", ".join(result.sources)} (base {yaml_float(e.nominal)})')


def identified_text(base_text: str, result: IdentificationResult) -> str:
    """The base params file's text with ``result``'s fitted values put in."""
    updates = result.updates()
    lines = base_text.splitlines()
    stack: list[tuple[int, str]] = []
    done: set[str] = set()
    section_end: dict[str, tuple[int, str]] = {}
    out: list[str] = []
    for line in lines:
        match = _KEY_LINE.match(line)
        if not match or line.lstrip().startswith('#'):
            out.append(line)
            continue
        indent, key, rest = len(match['indent']), match['key'], match['rest']
        while stack and stack[-1][0] >= indent:
            stack.pop()
        path = [k for _, k in stack]
        flat = '.'.join(path[path.index('ros__parameters') + 1:] + [key]) \
            if 'ros__parameters' in path else None
        value = rest.split('#', 1)[0].strip()
        if flat is not None and value and flat in updates:
            out.append(f'{match["indent"]}{key}: {yaml_float(updates[flat])}  '
                       + _comment(result, flat))
            done.add(flat)
        else:
            out.append(line)
        if flat is not None and '.' in flat:
            section_end[flat.rsplit('.', 1)[0]] = (len(out), match['indent'])
        if not value:
            stack.append((indent, key))
    missing = [k for k in updates if k not in done]
    for key in sorted(missing, key=lambda k: -section_end.get(k.rsplit('.', 1)[0], (0,))[0]):
        section, name = key.rsplit('.', 1)
        if section not in section_end:
            raise IdentificationError(f'the base config has no {section!r} section to put '
                                      f'{key!r} in')
        at, indent = section_end[section]
        out.insert(at, f'{indent}{name}: {yaml_float(updates[key])}  ' + _comment(result, key))
    header = [f'# Identified by rotpend_ros from {", ".join(result.sources)}: '
              f'{sum(e.status == "fitted" for e in result.physical.values())} values fitted',
              f'# ({result.anchor}; condition number {result.condition_number:.3g}); '
              'every other value is the base config\'s.']
    return '\n'.join(header + out) + '\n'


def write_identified(base_path: str | Path, result: IdentificationResult,
                     out_path: str | Path) -> RigConfig:
    """Write the identified YAML to ``out_path``; returns it loaded.

    Raises
    ------
    IdentificationError
        If nothing was fitted, or the file would not load (then nothing is written).
    """
    if not result.updates():
        raise IdentificationError('nothing was identified: no YAML written')
    text = identified_text(Path(base_path).read_text(encoding='utf-8'), result)
    out_path = Path(out_path)
    fd, tmp = tempfile.mkstemp(dir=out_path.parent or '.', prefix='.' + out_path.name,
                               suffix='.tmp')
    try:
        with os.fdopen(fd, 'w', encoding='utf-8') as stream:
            stream.write(text)
        try:
            loaded = RigConfig.from_file(tmp)
        except ConfigError as exc:
            raise IdentificationError(f'the identified config would not load: {exc}') from exc
        os.replace(tmp, out_path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return loaded
