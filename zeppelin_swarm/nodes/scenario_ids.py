"""``python -m zeppelin_swarm.nodes.scenario_ids FILE``: the follower ids of a consensus
scenario on one line (``scripts/run_swarm.sh`` starts one agent per id). A bad file prints one
line naming the problem and exits 2.
"""
import sys

from ..errors import ZeppelinError
from ..scenario.consensus import load_scenario

__all__ = ['main']


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print('usage: python -m zeppelin_swarm.nodes.scenario_ids SCENARIO', file=sys.stderr)
        return 2
    try:
        scenario = load_scenario(argv[0])
    except ZeppelinError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    print(' '.join(str(f.id) for f in scenario.followers))
    return 0


if __name__ == '__main__':
    sys.exit(main())
