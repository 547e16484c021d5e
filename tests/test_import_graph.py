"""The import graph of src/: no circle, and the thinking loop's branches never import the loop.

Built with `ast` from every import statement of every module, those inside functions and under
`if TYPE_CHECKING:` included (an import moved into a function hides a circle, it does not
remove it)."""

from __future__ import annotations

import ast
import pathlib

SRC = pathlib.Path(__file__).resolve().parent.parent / 'src'
BRANCHES = ('tli_thinking.inputs', 'tli_thinking.outputs', 'tli_thinking.actions')
LOOP = 'tli_thinking.loop'


def modules() -> dict[str, pathlib.Path]:
    """Dotted module name -> file, for every Python package under src/<package>/<package>."""
    found = {}
    for path in SRC.glob('*/*/**/*.py'):
        parts = path.relative_to(SRC).parts[1:]          # drop the colcon package folder
        if parts[0] in ('test', 'tests') or 'setup.py' in parts:
            continue
        name = '.'.join(parts)[:-3]
        found[name.removesuffix('.__init__')] = path
    return found


def imports_of(name: str, path: pathlib.Path, known: set[str]) -> set[str]:
    """The modules of src/ that a module imports, anywhere in its body."""
    package = name if path.name == '__init__.py' else name.rpartition('.')[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'), str(path))):
        if isinstance(node, ast.Import):
            targets = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ''
            if node.level:
                anchor = package.split('.')
                anchor = anchor[:len(anchor) - node.level + 1]
                base = '.'.join(anchor + ([base] if base else []))
            # `from pkg import mod` imports pkg.mod when that is a module
            targets = [f'{base}.{alias.name}' if f'{base}.{alias.name}' in known else base
                       for alias in node.names]
        else:
            continue
        for target in targets:
            while target and target not in known:
                target = target.rpartition('.')[0]
            if target and target != name:
                out.add(target)
    return out


def graph() -> dict[str, set[str]]:
    found = modules()
    known = set(found)
    return {name: imports_of(name, path, known) for name, path in found.items()}


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected set of more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            part = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                part.append(w)
                if w == v:
                    break
            if len(part) > 1:
                out.append(sorted(part))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def test_the_graph_is_read_from_every_package():
    edges = graph()
    assert {'tli_thinking.loop', 'tli_bringup.graph', 'tli_common.qos',
            'tli_perception.features'} <= set(edges)
    # imports inside functions count: node_main's import of dds is at the top, graph's of
    # node_main inside main()
    assert 'tli_common.node_main' in edges['tli_bringup.graph']


def test_no_module_of_src_takes_part_in_an_import_circle():
    found = cycles(graph())
    assert not found, 'import circles: ' + '; '.join(' <-> '.join(c) for c in found)


def test_the_branches_of_the_loop_never_import_the_loop():
    edges = graph()
    assert all(b in edges for b in BRANCHES)
    offending = [b for b in BRANCHES if LOOP in edges[b]]
    assert not offending, f'{offending} import {LOOP}'


def test_the_cycle_finder_finds_a_circle():
    assert cycles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': {'a'}}) == [['a', 'b', 'c']]
    assert cycles({'a': {'b'}, 'b': set()}) == []
