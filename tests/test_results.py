"""RESULTS.md and the README's results table are written from results/, never typed: they must
be what `python -m tli_bringup.experiments.results write` makes of the committed summaries."""

from __future__ import annotations

import csv
import json
import pathlib
import subprocess

import pytest

from tli_bringup.experiments import results

ROOT = pathlib.Path(__file__).resolve().parent.parent


def test_results_md_and_the_readme_table_follow_from_results():
    stale = [str(path.relative_to(ROOT)) for path, text in results.expected(ROOT).items()
             if not path.exists() or path.read_text() != text]
    assert not stale, (f'{stale} differ from results/: run python -m '
                       'tli_bringup.experiments.results write')


def _run_output(folder: pathlib.Path, spec, methods, value: float) -> None:
    """What tli_experiment writes for a spec (two rounds of `methods`, every metric `value`)."""
    out = folder / spec.name
    out.mkdir(parents=True)
    entry = {'rounds': 2, **{m.key: value for m in spec.metrics},
             **{f'{m.key}_std': 0.0 for m in spec.metrics}}
    summary = {'experiment': spec.name, 'title': spec.title, 'paper': spec.paper,
               'methods': {method: dict(entry) for method in methods}}
    (out / 'summary.json').write_text(json.dumps(summary))
    with (out / 'rounds.csv').open('w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(['method', 'round', 'seed'])
        for method in methods:
            writer.writerows([[method, 0, 1000], [method, 1, 1001]])


def test_collect_takes_complete_runs_and_write_makes_the_tables(tmp_path):
    root = tmp_path / 'repo'
    root.mkdir()
    subprocess.run(['git', 'init', '-q', str(root)], check=True)
    (root / 'README.md').write_text(f'# x\n\n{results.README_BEGIN}\nold\n{results.README_END}\n'
                                    'after\n')
    specs = results.specs()
    first, second = specs['feature_adaptation'], specs['routine_adaptation']
    _run_output(tmp_path / 'out', first, first.methods, 0.5)
    _run_output(tmp_path / 'out', second, second.methods[:-1], 0.25)     # a method missing
    said = results.collect(tmp_path / 'out', 'make experiments ROUNDS=2', root)
    assert said[0].startswith('took feature_adaptation: 2 rounds')
    assert said[1].startswith('left out routine_adaptation')
    run = json.loads((root / 'results' / 'feature_adaptation' / 'run.json').read_text())
    assert run['seeds'] == '1000-1001' and run['command'] == 'make experiments ROUNDS=2'
    assert not (root / 'results' / 'routine_adaptation').exists()

    texts = results.expected(root)
    md = texts[root / 'RESULTS.md']
    assert '| proposed | 0.500 (0.000)' in md and '| proposed (paper) | 0.845' in md
    assert 'EXPERIMENTS=routine_adaptation' in md            # said to be missing, not invented
    readme = texts[root / 'README.md']
    assert 'old' not in readme and readme.endswith('after\n')
    assert '| Experiment 1: input feature adaptation | 2 | Acc. 0.500 / 0.845;' in readme
    assert '| Experiment 3: action routine reconstruction | - | not in results/ yet (' in readme


def test_a_readme_without_the_markers_is_an_error(tmp_path):
    (tmp_path / 'README.md').write_text('# no table here\n')
    with pytest.raises(ValueError, match='no results table markers'):
        results.expected(tmp_path)
