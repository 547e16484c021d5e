"""The experiments' results as the repository keeps them, and RESULTS.md written from them.

    python -m tli_bringup.experiments.results collect OUTPUT [--command TEXT]
    python -m tli_bringup.experiments.results write
    python -m tli_bringup.experiments.results check

`collect` copies what a `tli_experiment` run wrote into OUTPUT/<experiment>/ (`summary.json`,
`rounds.csv`) to `results/<experiment>/`, with `run.json`: the commit the run was made at (that
of the checkout OUTPUT lies in, or `--commit`), the command, the date, the rounds and seeds.
It takes only complete summaries and says what it leaves out. `write` makes RESULTS.md and the
results table of README.md from `results/`; `check` exits 1 when either differs from what
`write` would make (a test runs it). A change that moves a table commits the new summaries
and runs `write`.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import json
import pathlib
import shutil
import subprocess
import sys
from collections.abc import Mapping
from typing import Any

from tli_bringup.experiments.protocol import ExperimentSpec, results_lines

ROOT = pathlib.Path(__file__).resolve().parents[4]     # the repository (in the source tree)
README_BEGIN = '<!-- results table: written by python -m tli_bringup.experiments.results write -->'
README_END = '<!-- end of the results table -->'
HEADLINE = 4        # the paper's metrics the README's table shows per experiment


def specs() -> dict[str, ExperimentSpec]:
    from tli_bringup.experiments.runner import EXPERIMENTS
    return {name: module.SPEC for name, module in EXPERIMENTS.items()}


def load(root: pathlib.Path = ROOT) -> dict[str, dict[str, Any]]:
    """experiment -> {'summary': ..., 'run': ...} for every experiment results/ holds."""
    out = {}
    for name in specs():
        folder = root / 'results' / name
        if (folder / 'summary.json').exists():
            out[name] = {'summary': json.loads((folder / 'summary.json').read_text()),
                         'run': json.loads((folder / 'run.json').read_text())
                         if (folder / 'run.json').exists() else {}}
    return out


def _run_line(run: Mapping[str, Any]) -> str:
    parts = []
    if run.get('command'):
        parts.append(f"`{run['command']}`")
    if run.get('commit'):
        parts.append(f"at {run['commit'][:10]}")
    if run.get('date'):
        parts.append(f"on {run['date']}")
    if run.get('seeds'):
        parts.append(f"seeds {run['seeds']}")
    return 'Run: ' + ', '.join(parts) + '.' if parts else ''


def results_md(held: Mapping[str, Mapping[str, Any]]) -> str:
    lines = ['# Results', '',
             'Written by `python -m tli_bringup.experiments.results write` from the summaries in',
             '[`results/`](results/) (do not edit by hand). How each experiment is run, what its',
             'metrics mean and how they compare with earlier revisions: '
             '[docs/results.md](docs/results.md).', '']
    for name, spec in specs().items():
        lines += [f'## {spec.title}', '']
        if name not in held:
            lines += ['Not in `results/` yet: run `make experiments '
                      f'EXPERIMENTS={name}`, then `collect` and `write`. The last figures '
                      'kept by hand are in [docs/results.md](docs/results.md).', '']
            continue
        run = _run_line(held[name]['run'])
        lines += ([run, ''] if run else []) + results_lines(spec, held[name]['summary']) + ['']
    return '\n'.join(lines).rstrip() + '\n'


def readme_table(held: Mapping[str, Mapping[str, Any]]) -> str:
    """The README's short table: the proposed method against the paper's, per experiment."""
    lines = [README_BEGIN, '', '| Experiment | Rounds | Proposed: ours / paper |', '|---|---|---|']
    for name, spec in specs().items():
        paper = spec.paper.get('proposed', {})
        if name not in held:
            lines.append(f'| {spec.title} | - | not in results/ yet ([docs/results.md]'
                         '(docs/results.md) has the last figures kept by hand) |')
            continue
        ours = held[name]['summary']['methods'].get('proposed', {})
        cells = [f'{m.column} {ours[m.key]:.{m.digits}f} / {paper[m.key]:.{m.digits}f}'
                 for m in spec.metrics if m.key in paper and m.key in ours][:HEADLINE]
        lines.append(f"| {spec.title} | {ours.get('rounds', 0)} | {'; '.join(cells)} |")
    return '\n'.join(lines + ['', README_END])


def readme_with(text: str, table: str) -> str:
    start, end = text.find(README_BEGIN), text.find(README_END)
    if start < 0 or end < start:
        raise ValueError(f'README.md has no results table markers ({README_BEGIN!r} ... '
                         f'{README_END!r})')
    return text[:start] + table + text[end + len(README_END):]


def expected(root: pathlib.Path = ROOT) -> dict[pathlib.Path, str]:
    held = load(root)
    readme = root / 'README.md'
    return {root / 'RESULTS.md': results_md(held),
            readme: readme_with(readme.read_text(), readme_table(held))}


def _commit(folder: pathlib.Path) -> str:
    return subprocess.run(['git', '-C', str(folder), 'rev-parse', 'HEAD'], capture_output=True,
                          text=True).stdout.strip()


def collect(output: pathlib.Path, command: str, root: pathlib.Path = ROOT,
            commit: str = '') -> list[str]:
    """A run's complete summaries into results/; what was taken and what was left out. The
    commit is the one given, else that of the checkout the output folder lies in (the run's),
    else this repository's."""
    said = []
    commit = commit or _commit(output) or _commit(root)
    for name, spec in specs().items():
        source = output / name
        if not (source / 'summary.json').exists():
            continue
        summary = json.loads((source / 'summary.json').read_text())
        rounds = {m: e['rounds'] for m, e in summary['methods'].items()}
        missing = [m for m in spec.methods if m not in rounds]
        if missing or len(set(rounds.values())) != 1:
            said.append(f'left out {name}: methods {missing} missing or rounds differ {rounds}')
            continue
        seeds = []
        with (source / 'rounds.csv').open() as f:
            seeds = sorted({int(r['seed']) for r in csv.DictReader(f) if r['seed']})
        target = root / 'results' / name
        target.mkdir(parents=True, exist_ok=True)
        for file in ('summary.json', 'rounds.csv'):
            shutil.copyfile(source / file, target / file)
        run = {'command': command, 'commit': commit,
               'date': datetime.date.today().isoformat(), 'rounds': next(iter(rounds.values())),
               'seeds': f'{seeds[0]}-{seeds[-1]}' if seeds else ''}
        (target / 'run.json').write_text(json.dumps(run, indent=2, sort_keys=True) + '\n')
        said.append(f'took {name}: {run["rounds"]} rounds of {list(rounds)}')
    return said


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='what', required=True)
    take = sub.add_parser('collect', help="a run's summaries into results/")
    take.add_argument('output', type=pathlib.Path, help="the run's --output folder")
    take.add_argument('--command', default='make experiments',
                      help='the command that made the run (written into run.json)')
    take.add_argument('--commit', default='',
                      help="the commit the run was made at (default: the output folder's "
                           "checkout's, else this repository's)")
    sub.add_parser('write', help='RESULTS.md and the README table from results/')
    sub.add_parser('check', help='exit 1 when RESULTS.md or the README table is stale')
    args = parser.parse_args(argv)
    if args.what == 'collect':
        for line in collect(args.output, args.command, commit=args.commit):
            print(line)
        return 0
    stale = []
    for path, text in expected().items():
        if args.what == 'write':
            path.write_text(text)
            print(f'wrote {path}')
        elif not path.exists() or path.read_text() != text:
            stale.append(str(path))
    if stale:
        print('stale (run python -m tli_bringup.experiments.results write): '
              + ', '.join(stale), file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
