"""Helpers of the scenario tests: a shipped scenario as data, changed, written and refused."""

import pathlib

import pytest
import yaml

from tli_sim.scenario import (load_scenario, ScenarioError)


SCENARIO_DIR = pathlib.Path(__file__).resolve().parents[2] / 'src' / 'tli_sim' / 'scenarios'


def base_scenario(name: str = 'feature_adaptation') -> dict:
    return yaml.safe_load((SCENARIO_DIR / f'{name}.yaml').read_text())


def write_scenario(tmp_path: pathlib.Path, data: dict | str) -> pathlib.Path:
    path = tmp_path / 'broken.yaml'
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return path


def set_field(data: dict, path: tuple, value) -> dict:
    node = data
    for key in path[:-1]:
        node = node[key]
    if value is DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


DELETE = object()


def assert_refused(tmp_path: pathlib.Path, data: dict | str, expected: str) -> None:
    """The loader refuses the data with a message naming the file and `expected`."""
    broken = write_scenario(tmp_path, data)
    with pytest.raises(ScenarioError) as error:
        load_scenario(broken)
    message = str(error.value)
    assert str(broken) in message, message
    assert expected in message, message
