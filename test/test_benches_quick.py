"""The in-process planning benchmarks run from the source tree and print one JSON object each
(``bench planner-cycle`` and ``bench mission`` crashed at start: they wrote ``duration`` into
the frozen MissionScenario and looked for config/ one folder too low)."""
import json

import pytest

from zeppelin_swarm import cli


@pytest.mark.parametrize('name', ['planner-cycle', 'mission', 'planner-deaths', 'vehicle-lost',
                                  'partitions', 'follower-deaths'])
def test_bench_quick_runs_and_prints_json(name, capsys):
    assert cli.main(['bench', name, '--quick']) in (0, None)
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out['name'] == name and out['n'] >= 1 and out['median'] > 0
    if name == 'vehicle-lost':        # its goal: every flight a brake could keep clear is safe
        assert out['avoidable_safe'] == out['avoidable'], out
