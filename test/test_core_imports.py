"""Core's imports point one way: no cycle inside rotpend_ros.core, nothing of nodes/ or tools/.

Read with ast, nothing executed: every import counts, also those inside functions and under
``if TYPE_CHECKING``, since each is an arrow of the design.  Importing ``a.b.c`` also runs the
packages ``a.b`` and ``a`` (unless the importer lives inside them), so those are arrows too.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

from repo_paths import CORE, REPO

pytestmark = pytest.mark.unit


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def import_graph(package_dir: Path, root: Path) -> dict[str, set[str]]:
    """module -> every module it imports (absolute names), for the package's modules."""
    modules = {module_name(p, root): p for p in package_dir.rglob('*.py')}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        is_package = path.name == '__init__.py'
        targets: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ''
                if node.level:  # relative: resolve against this module's package
                    pkg = name.split('.') if is_package else name.split('.')[:-1]
                    pkg = pkg[:len(pkg) - node.level + 1]
                    base = '.'.join(pkg + ([base] if base else []))
                # ``from pkg import sub`` imports the submodule pkg.sub where there is one;
                # pkg itself counts when a name is taken from it
                subs = {f'{base}.{a.name}' for a in node.names} & set(modules)
                targets.update(subs)
                if len(subs) < len(node.names):
                    targets.add(base)
        edges = set()
        for target in targets:
            parts = target.split('.')
            for k in range(1, len(parts) + 1):
                parent = '.'.join(parts[:k])
                ancestor_of_importer = name == parent or name.startswith(parent + '.')
                if k < len(parts) and ancestor_of_importer:
                    continue
                edges.add(parent)
        graph[name] = {t for t in edges if t != name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle among the graph's own nodes, as a path that ends where it starts, or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if nxt not in graph:
                continue
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        path.pop()
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state:
            found = visit(start)
            if found:
                return found
    return None


GRAPH = import_graph(CORE, REPO)


def test_the_walk_sees_core():
    assert len(GRAPH) > 40 and sum(len(e) for e in GRAPH.values()) > 100
    assert 'rotpend_ros.core.host.driver' in GRAPH['rotpend_ros.core.config']


def test_no_import_cycle_inside_core():
    assert find_cycle(GRAPH) is None, ' -> '.join(find_cycle(GRAPH) or [])


def test_core_imports_neither_nodes_nor_tools():
    bad = sorted(f'{m} -> {t}' for m, targets in GRAPH.items() for t in targets
                 if t.startswith(('rotpend_ros.nodes', 'rotpend_ros.tools')))
    assert bad == []


def test_only_config_and_the_layers_above_it_know_rigconfig():
    """The layers below the config (model, measure, sim, link, host, device, control, plants,
    wire and the utilities) take plain parameters: none of them imports config."""
    below = ('model', 'measure', 'sim', 'link', 'host', 'device', 'control', 'plants', 'wire',
             'schema', 'wrapping', 'stats')
    prefixes = tuple(f'rotpend_ros.core.{b}' for b in below)
    users = sorted(m for m, targets in GRAPH.items() if 'rotpend_ros.core.config' in targets)
    assert 'rotpend_ros.core.studies.closed_loop' in users  # the walk sees config's users
    assert [m for m in users if m.startswith(prefixes)] == []


def test_the_walk_finds_a_planted_cycle_and_a_type_checking_import(tmp_path):
    pkg = tmp_path / 'pkg'
    (pkg / 'sub').mkdir(parents=True)
    (pkg / '__init__.py').write_text('')
    (pkg / 'sub' / '__init__.py').write_text('from pkg.sub import b\n')
    (pkg / 'a.py').write_text('from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n'
                              '    from pkg.sub.b import B\n')
    (pkg / 'sub' / 'b.py').write_text('def f():\n    from pkg import a\n')
    graph = import_graph(pkg, tmp_path)
    assert graph['pkg.sub'] == {'pkg.sub.b'}  # its own submodule, not itself
    cycle = find_cycle(graph)
    assert cycle is not None and cycle[0] == cycle[-1] and {'pkg.a', 'pkg.sub.b'} <= set(cycle)


def test_architecture_layout_lists_every_module_of_core():
    """doc/architecture.md's layout block names each core module under its folder, and no
    other."""
    import re
    page = (REPO / 'doc' / 'architecture.md').read_text()
    block = page[page.index('## Layout'):]
    block = block[block.index('```') + 4:]
    block = block[:block.index('```')]
    listed, folder = set(), None
    for line in block.splitlines():
        if line.startswith('rotpend_ros/'):
            folder = line.split()[0] if line.startswith('rotpend_ros/core/') else None
            continue
        if folder is None:
            continue
        head = line[:20].strip()
        if head:
            sub = head if head.endswith('/') else ''
        names = re.findall(r'\b(\w+\.py)\b', line[18:] if not head.endswith('.py') else line)
        listed.update(f'{sub}{n}' for n in names)
    tree = {str(p.relative_to(CORE)) for p in CORE.rglob('*.py') if p.name != '__init__.py'}
    assert listed == tree
