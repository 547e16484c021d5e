"""The thinking core owns its state: no module of src/ but the loop assigns to an attribute of
the core (`core.x = ...`, `self.core.x += ...`, `core.outputs.names = ...`). A branch returns
what it found and calls the core's methods; the node wires and calls them."""

from __future__ import annotations

import ast
import pathlib

SRC = pathlib.Path(__file__).resolve().parents[2] / 'src'
LOOP = SRC / 'tli_thinking' / 'tli_thinking' / 'loop.py'


def _reaches_core(node: ast.expr) -> bool:
    """The expression is `core`, `self.core` or an attribute path through either."""
    while isinstance(node, ast.Attribute):
        if node.attr == 'core':
            return True
        node = node.value
    return isinstance(node, ast.Name) and node.id == 'core'


def _targets(node: ast.AST) -> list[ast.expr]:
    if isinstance(node, ast.Assign):
        found = list(node.targets)
    elif isinstance(node, (ast.AugAssign, ast.AnnAssign)):
        found = [node.target]
    else:
        return []
    out = []
    while found:
        target = found.pop()
        if isinstance(target, (ast.Tuple, ast.List)):
            found.extend(target.elts)
        else:
            out.append(target)
    return out


def core_writes(path: pathlib.Path, root: pathlib.Path = SRC) -> list[str]:
    """`file:line attribute` of every assignment to an attribute reached through the core."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'), str(path))):
        for target in _targets(node):
            if isinstance(target, ast.Attribute) and _reaches_core(target.value):
                out.append(f'{path.relative_to(root)}:{node.lineno} {ast.unparse(target)}')
    return out


def test_the_ownership_check_sees_writes_through_the_core(tmp_path):
    sample = tmp_path / 'sample.py'
    sample.write_text('def f(core, self):\n    core.accepted += 1\n    self.core.need = None\n'
                      '    core.outputs.names = set()\n    a, self.core.plan_id = 1, 2\n'
                      '    self.count = core.cycles\n')
    found = sorted(line.split(' ')[1] for line in core_writes(sample, tmp_path))
    assert found == ['core.accepted', 'core.outputs.names', 'self.core.need',
                     'self.core.plan_id']


def test_nothing_outside_the_loop_writes_the_cores_attributes():
    writes = [w for path in sorted(SRC.glob('*/*/**/*.py')) if path != LOOP
              for w in core_writes(path)]
    assert not writes, 'written outside tli_thinking.loop:\n' + '\n'.join(writes)
