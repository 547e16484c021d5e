"""Static checks: lint (as ament_flake8 would), and the rule that the robot is not told answers.

Thinking and learning code must never import the simulator, open a scenario file, or name an
object, category or feature that a scenario defines: those are discovered from evidence.
"""

import ast
import pathlib
import re
import subprocess
import sys

import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
BLIND_PACKAGES = ('tli_thinking', 'tli_learning')


def _python_files(package: str) -> list[pathlib.Path]:
    files = sorted((ROOT / 'src' / package / package).rglob('*.py'))
    assert files, f'no sources found for {package}'
    return files


def _scenario_names() -> set[str]:
    names: set[str] = set()
    for path in (ROOT / 'src' / 'tli_sim' / 'scenarios').glob('*.yaml'):
        data = yaml.safe_load(path.read_text())
        for obj in data.get('objects', []):
            names.update(str(obj[k]).lower() for k in ('name', 'category') if k in obj)
        perception = data.get('perception', {})
        for key in ('offered_features', 'initial_features'):
            names.update(str(f).lower() for f in perception.get(key, []))
        names.update(str(f).lower() for f in data.get('evaluation', {}).get('useful_features', []))
    return names


def _device_names() -> set[str]:
    """Buttons, lamp labels and modes of the shipped devices."""
    names: set[str] = set()
    for path in (ROOT / 'src' / 'tli_sim' / 'devices').glob('*.yaml'):
        device = yaml.safe_load(path.read_text()).get('device', {})
        names.update(str(b['name']).lower() for b in device.get('buttons', []))
        names.update(str(label).lower() for row in device.get('display', {}).get('rows', [])
                     for label in row)
        names.update(str(m).lower() for m in device.get('behaviour', {}).get('modes', []))
    return names


def _non_doc_strings(tree: ast.AST) -> list[str]:
    docs = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            if (node.body and isinstance(node.body[0], ast.Expr)
                    and isinstance(node.body[0].value, ast.Constant)):
                docs.add(id(node.body[0].value))
    return [n.value for n in ast.walk(tree)
            if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in docs]


def test_scenarios_define_names_to_check():
    assert {'colour', 'shape'} <= _scenario_names()
    assert {'quick', 'power', 'program'} <= _device_names()


@pytest.mark.parametrize('package', BLIND_PACKAGES)
def test_blind_packages_name_no_button_or_mode(package):
    """Device names are common words ('start'), so only their use as a name is refused: a
    string that is one of them or an action on one ('press:<button>'), or an identifier."""
    names = _device_names()
    for path in _python_files(package):
        tree = ast.parse(path.read_text())
        for text in _non_doc_strings(tree):
            words = set(re.findall(r'(?<=:)[a-z_]+', text.lower())) | {text.lower().strip()}
            assert not words & names, f'{path} names {sorted(words & names)} in {text!r}'
        identifiers = {n.id.lower() for n in ast.walk(tree) if isinstance(n, ast.Name)}
        assert not identifiers & names, f'{path} uses {sorted(identifiers & names)}'


@pytest.mark.parametrize('package', BLIND_PACKAGES)
def test_blind_packages_do_not_import_the_world_or_read_scenarios(package):
    for path in _python_files(package):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                mods = [node.module or '']
            else:
                continue
            assert not any(m.split('.')[0] == 'tli_sim' for m in mods), f'{path} imports tli_sim'
            assert not any(m.split('.')[0] == 'yaml' for m in mods), f'{path} imports yaml'
        for text in _non_doc_strings(tree):
            assert 'scenario' not in text.lower(), f'{path} mentions a scenario: {text!r}'
            assert not re.search(r'\.ya?ml\b', text), f'{path} names a YAML file: {text!r}'


@pytest.mark.parametrize('package', BLIND_PACKAGES)
def test_blind_packages_name_no_object_category_or_feature(package):
    names = _scenario_names()
    for path in _python_files(package):
        tree = ast.parse(path.read_text())
        for text in _non_doc_strings(tree):
            tokens = set(re.findall(r'[a-z_]+', text.lower()))
            hits = tokens & names
            assert not hits, f'{path} names {sorted(hits)} in {text!r}'
        identifiers = {n.id.lower() for n in ast.walk(tree) if isinstance(n, ast.Name)}
        identifiers |= {n.attr.lower() for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
        objects = names - {'shape', 'size', 'position', 'weight', 'texture', 'colour', 'color'}
        assert not identifiers & objects, f'{path} uses {sorted(identifiers & objects)}'


def test_lint():
    result = subprocess.run([sys.executable, '-m', 'ruff', 'check', 'src', 'tests', 'scripts'],
                            cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


TRUTH_SERVICES = ('EpisodeTruth', 'DeviceTruth', 'SelectWorld', 'ResetWorld')


@pytest.mark.parametrize('package', BLIND_PACKAGES)
def test_blind_packages_neither_name_objects_nor_anomalies_in_requests_nor_ask_for_truth(
        package):
    """The world's requests can name an object and force an anomaly (the evaluator's tests);
    thinking and learning never fill those fields and never use the services that answer
    with the world's truth or choose the world."""
    for path in _python_files(package):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.keyword):
                assert node.arg not in ('object_name', 'anomaly'), \
                    f'{path}:{node.value.lineno} sets {node.arg} in a call'
            elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
                assert node.attr not in ('object_name', 'anomaly'), \
                    f'{path}:{node.lineno} assigns .{node.attr}'
            elif isinstance(node, (ast.Name, ast.alias)):
                name = node.id if isinstance(node, ast.Name) else node.name
                assert name not in TRUTH_SERVICES, f'{path} uses {name}'
