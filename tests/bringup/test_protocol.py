"""The experiment protocol: per-round files with a completion flag, resume, tables and plots."""

import json

import pytest
from tli_bringup.experiments.protocol import (ExperimentSpec, load_round, Metric, round_path,
                                              results_lines, run_rounds, summarise,
                                              write_outputs)

SPEC = ExperimentSpec(name='toy', title='Toy experiment', methods=('a', 'b'),
                      metrics=(Metric('score', 'S'), Metric('cost', 'C', 1)),
                      paper={'a': {'score': 0.5}}, plots=(('score', 'score'), ('cost', 'cost')))


class Interrupted(BaseException):
    """Stands for a killed run (as KeyboardInterrupt, not an Exception a round raises)."""


def test_resume_after_interruption_reruns_only_incomplete_rounds(tmp_path):
    calls = []
    interrupt = [True]

    def flaky(method, index):
        calls.append((method, index))
        if (method, index) == ('a', 2) and interrupt:
            interrupt.pop()
            raise Interrupted  # the run is killed in the middle of round 2
        return {'score': index / 10, 'cost': 1.0, 'seed': index}

    with pytest.raises(Interrupted):
        run_rounds(SPEC, tmp_path, 4, ['a'], flaky)
    assert [load_round(round_path(tmp_path, 'a', i)) is not None for i in range(4)] == \
        [True, True, False, False]
    # A partial file (no completion flag) from a crash is not taken as done.
    round_path(tmp_path, 'a', 2).write_text(json.dumps({'score': 99}))
    calls.clear()
    results = run_rounds(SPEC, tmp_path, 4, ['a'], flaky)
    assert calls == [('a', 2), ('a', 3)]
    assert [r['score'] for r in results['a']] == [0.0, 0.1, 0.2, 0.3]
    assert all(r['complete'] and r['method'] == 'a' for r in results['a'])


def test_a_failing_round_is_reported_the_others_run_and_the_next_run_retries_it(tmp_path,
                                                                               capsys):
    from tli_bringup.experiments.protocol import RoundsFailed

    calls = []
    fail = [True]

    def flaky(method, index):
        calls.append((method, index))
        if (method, index) == ('a', 1) and fail:
            fail.pop()
            raise TimeoutError('memory did not answer')
        return {'score': index / 10, 'cost': 1.0}

    with pytest.raises(RoundsFailed, match='a 1: TimeoutError: memory did not answer'):
        run_rounds(SPEC, tmp_path, 3, ['a'], flaky)
    assert 'round 1 of a failed: TimeoutError' in capsys.readouterr().err
    assert [load_round(round_path(tmp_path, 'a', i)) is not None for i in range(3)] == \
        [True, False, True]
    calls.clear()
    results = run_rounds(SPEC, tmp_path, 3, ['a'], flaky)
    assert calls == [('a', 1)] and [r['score'] for r in results['a']] == [0.0, 0.1, 0.2]


def test_rounds_record_their_parameters_and_a_run_with_others_is_refused(tmp_path):
    calls = []

    def one(method, index):
        calls.append(index)
        return {'score': 1.0, 'cost': 1.0}

    params = {'thinking_node': {'category_extensions': 2}}
    results = run_rounds(SPEC, tmp_path, 2, ['a'], one, params=params)
    assert [r['params'] for r in results['a']] == [params, params]
    run_rounds(SPEC, tmp_path, 2, ['a'], one, params=params)   # the same: resumed, none run
    assert calls == [0, 1]
    with pytest.raises(ValueError, match='another --output'):
        run_rounds(SPEC, tmp_path, 3, ['a'], one)    # the defaults would mix with them
    assert calls == [0, 1]
    # a round file from before parameters were recorded ran with the defaults
    data = json.loads(round_path(tmp_path, 'a', 0).read_text())
    del data['params']
    round_path(tmp_path, 'a', 0).write_text(json.dumps(data))
    with pytest.raises(ValueError, match='round_00.json was run with the parameters {}'):
        run_rounds(SPEC, tmp_path, 1, ['a'], one, params=params)


def test_unknown_method_is_refused(tmp_path):
    with pytest.raises(ValueError, match="no method 'c'"):
        run_rounds(SPEC, tmp_path, 1, ['c'], lambda m, i: {})


def test_outputs(tmp_path):
    results = run_rounds(SPEC, tmp_path, 3, ['a', 'b'],
                         lambda m, i: {'score': i + (m == 'b'), 'cost': 2.0})
    summary = summarise(SPEC, results)
    assert summary['methods']['a']['score'] == pytest.approx(1.0)
    assert summary['methods']['b']['score'] == pytest.approx(2.0)
    assert summary['methods']['a']['score_std'] == pytest.approx(1.0)
    written = {p.name for p in write_outputs(SPEC, tmp_path, summary, results)}
    assert written == {'summary.json', 'results.csv', 'rounds.csv', 'results.md', 'score.png',
                       'cost.png'}  # cost has no paper figure: the plot must still work
    table = (tmp_path / 'results.md').read_text()
    assert '| a | 1.000 (1.000) | 2.0 (0.0) |' in table and '(paper)' in table
    assert json.loads((tmp_path / 'summary.json').read_text())['methods']['b']['rounds'] == 3
    assert (tmp_path / 'score.png').read_bytes()[:4] == b'\x89PNG'


def test_pooled_rates_sum_the_rounds_counts(tmp_path):
    from tli_bringup.experiments.protocol import Pooled
    spec = ExperimentSpec(name='toy', title='Toy', methods=('a', 'b'),
                          metrics=(Metric('score', 'S'),), paper={}, plots=(),
                          pooled=(Pooled('recall', 'counts', 'Recall by kind'),))
    rounds = {0: {'x': [1, 2], 'y': [0, 1]}, 1: {'x': [3, 3]}, 2: {}}
    results = run_rounds(spec, tmp_path, 3, ['a', 'b'],
                         lambda m, i: {'score': 1.0, 'counts': rounds[i] if m == 'a' else {}})
    summary = summarise(spec, results)
    # pooled: (1 + 3) / (2 + 3), not the mean of the rounds' rates (0.5 and 1.0)
    assert summary['pooled']['recall']['a'] == {
        'x': {'hits': 4, 'shown': 5, 'rate': pytest.approx(0.8)},
        'y': {'hits': 0, 'shown': 1, 'rate': 0.0}}
    assert summary['pooled']['recall']['b'] == {}
    write_outputs(spec, tmp_path, summary, results)
    table = (tmp_path / 'results.md').read_text()
    assert '| a | 0.800 (4/5) | 0.000 (0/1) |' in table and '| b |' not in table.split(
        'Recall by kind')[1]


def test_pooled_table_lists_the_methods_in_the_experiments_order():
    from tli_bringup.experiments.protocol import Pooled
    spec = ExperimentSpec(name='toy', title='Toy', methods=('zeta', 'alpha'),
                          metrics=(Metric('score', 'S'),), paper={}, plots=(),
                          pooled=(Pooled('recall', 'counts', 'Recall by kind'),))
    counts = {'x': {'hits': 1, 'shown': 2, 'rate': 0.5}}
    # a summary read back from disk has its keys sorted
    summary = {'methods': {'alpha': {'rounds': 1, 'score': 1.0, 'score_std': 0.0},
                           'zeta': {'rounds': 1, 'score': 1.0, 'score_std': 0.0}},
               'pooled': {'recall': {'alpha': counts, 'zeta': counts}}}
    pooled = '\n'.join(results_lines(spec, summary)).split('Recall by kind')[1]
    assert pooled.index('| zeta |') < pooled.index('| alpha |')
