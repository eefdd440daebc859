"""``zeppelin-swarm simulate`` and ``zeppelin-swarm tune`` for ``kind: consensus`` scenarios."""
import argparse
import json
import sys

from ..scenario.consensus import load_scenario
from ..sim import consensus
from .plots import plot_consensus

__all__ = ['simulate_main', 'tune_main']


def _parser(name, description):
    parser = argparse.ArgumentParser(prog=f'zeppelin-swarm {name}', description=description)
    parser.add_argument('scenario', help='a kind: consensus scenario (YAML)')
    return parser


def _warn(name, warnings):
    for text in warnings:
        print(f'zeppelin-swarm {name}: warning: {text}', file=sys.stderr)


def simulate_main(argv):
    """Run a consensus scenario; print metrics (``--json``: one JSON object) and plot."""
    parser = _parser('simulate', 'run a kind: consensus scenario in-process (Sections 2-3)')
    parser.add_argument('--json', action='store_true', help='print one JSON object of metrics')
    parser.add_argument('--plot', metavar='FILE.png', help='draw errors, actuator and observer')
    parser.add_argument('--epsilon', type=float, help='override control.epsilon')
    opts = parser.parse_args(argv)
    scenario = load_scenario(opts.scenario)
    search = None
    if opts.epsilon is None and scenario.epsilon == 'auto':
        search = consensus.tune(scenario)
        des = search.design
        print(f'zeppelin-swarm simulate: epsilon: auto chose eps = {search.eps:g}; '
              f'{consensus.certificate_text(search.chosen.certificate)}', file=sys.stderr)
    else:
        des = consensus.designed(scenario, opts.epsilon)
    _warn('simulate', des.warnings)
    result = consensus.simulate(des)
    if opts.plot:
        plot_consensus(result, opts.plot)
    out = consensus.metrics(result)
    if search is not None:
        out['epsilon_search'] = dict(epsilon=search.eps, certificate=search.chosen.certificate)
    if opts.json:
        print(json.dumps(out))
    else:
        print(f"{opts.scenario}: converged = {out['converged']}  eps = {out['epsilon']:g}  "
              f"mu = {out['mu']:.4g}  observer error (final) = {out['observer_error_final']:.3g}")
        for f in out['followers']:
            print(f"  follower {f['id']}: tail max |e| = {f['tail_error_max']:.3g}, final "
                  f"|e| = {f['final_error']:.3g}, saturated position "
                  f"{100 * f['position_saturation_fraction']:.1f}% rate "
                  f"{100 * f['rate_saturation_fraction']:.1f}%")
    return 0


def tune_main(argv):
    """Choose eps for a scenario's initial set and print the search."""
    parser = _parser('tune', 'choose epsilon for a consensus scenario and print the search')
    parser.add_argument('--json', action='store_true', help='print the search as JSON')
    parser.add_argument('--refine', action='store_true',
                        help='bisect to the largest eps (as control.epsilon_refine: true)')
    opts = parser.parse_args(argv)
    result = consensus.tune(load_scenario(opts.scenario), refine=True if opts.refine else None)
    report = consensus.tune_report(result)
    if opts.json:
        print(json.dumps(report))
        return 0
    for step in report['steps']:
        tail = step['tail_error_max']
        error = (f"tail error {tail:.3g}" if tail is not None else
                 f"|e| {step['error_now']:.3g} at t = {step['t_end']:.3g} s (stopped early)"
                 if 'error_now' in step else f"stopped at t = {step['t_end']:.3g} s")
        head = (f"eps = {step['eps']:<10.4g}{' (bisection)' if step['refine'] else ''} "
                f"{'converged' if step['ok'] else 'not converged (' + step['verdict'] + ')'}"
                f"  {error}  {step['seconds']:.1f} s")
        print(head)
        print(f"    {step['reason']}")
        if step['ok']:
            print(f"    {consensus.certificate_text(step['certificate'])}")
    print(f"chosen eps = {report['epsilon']:g}: {report['certificate_text']}")
    if report['next_larger']:
        print(f"next larger eps = {report['next_larger']['eps']:g} failed: "
              f"{report['next_larger']['reason']}")
    print(f"search took {report['seconds']:.1f} s")
    return 0
