"""The eps search of ``epsilon: auto``: the converged and diverged criteria, early stops that
never change a verdict, the low-gain certificate reported (not gated on), bisection, and the
message when no eps works."""
import numpy as np
import pytest

from zeppelin_swarm.agent.design import design
from zeppelin_swarm.config import Section
from zeppelin_swarm.core import tuning
from zeppelin_swarm.errors import AssumptionError
from zeppelin_swarm.scenario.consensus import parse_scenario
from zeppelin_swarm.sim import consensus as cs

OSC = dict(S=[[0, 0.5], [-0.5, 0]], Q=[[-1, 0]], w0=[1.0, 0.0])
DI = dict(A=[[0, 1], [0, 0]], B=[[0], [1]], C=[[1, 0]])


def _far(x0, grid, duration=120.0, dt=0.004, edges=((0, 1),), **control):
    """Double integrators starting at ``x0`` (one per follower) behind an oscillating leader
    with p = 0.5, r = 0.3 (Assumption 4 margins 0.25 and 0.175), as chain_far.yaml."""
    doc = dict(kind='consensus', leader=OSC,
               followers=[dict(id=k + 1, x0=[float(x), 0.0], **DI) for k, x in enumerate(x0)],
               graph=dict(edges=[list(e) for e in edges]),
               actuator=dict(position_limit=0.5, rate_limit=0.3),
               control=dict(epsilon='auto', mu=1.0, epsilon_grid=list(grid), **control),
               sim=dict(duration=duration, dt=dt, tail=5.0))
    return parse_scenario(Section(doc, 'test'))


def test_tail_verdict_definitions():
    t = np.linspace(0, 20, 201)
    shrink = np.exp(-t)[:, None]
    v = tuning.tail_verdict(t, shrink, shrink[-40:].max(axis=0), 0.01, 5.0)
    assert v.converged
    grow = 5e-3 * np.exp(0.5 * (t - 20))[:, None]          # below tol, above the floor, growing
    v = tuning.tail_verdict(t, grow, grow[-40:].max(axis=0), 0.01, 5.0)
    assert v.kind == 'growing' and not v.converged
    slow = np.exp(-0.1 * t)[:, None]
    v = tuning.tail_verdict(t, slow, slow[-40:].max(axis=0), 0.01, 5.0)
    assert v.kind == 'slow' and v.details['t_to_tolerance'] == pytest.approx(46.05, rel=0.05)
    flat = np.ones((len(t), 1))
    assert tuning.tail_verdict(t, flat, flat[-1], 0.01, 5.0).kind == 'bounded'
    nan = np.full((len(t), 1), np.nan)
    assert not tuning.tail_verdict(t, nan, nan[-1], 0.01, 5.0).converged


def test_divergence_watch_bound():
    watch = tuning.DivergenceWatch([0.5, 3.0], factor=10)
    assert watch.bound == 30.0
    assert watch(1.0, np.array([29.0, 1.0])) is None
    assert watch(2.0, np.array([1.0, 31.0])) == 'diverged'
    assert watch.verdict.follower == 1 and watch.verdict.t == 2.0
    assert tuning.DivergenceWatch([0.1], 10).bound == 10.0                 # max(1, |e(0)|)


def test_late_certificate_is_accepted():
    """Planted: a follower 15 m behind converges at eps = 0.05, but the proof's low-gain
    condition fails long after the observer has converged (the old search rejected it) and
    holds only from much later on. The eps is accepted, with that certificate."""
    sc = _far([-15.0], [0.05])
    result = cs.tune(sc)
    assert result.eps == 0.05
    cert = result.chosen.certificate
    assert cert['holds'] and cert['excess_last'] > 0         # violated after the observer ...
    assert cert['t_from'] > cert['t_observer'] + 10.0         # ... converged; holds 10+ s later
    res = cs.simulate(result.design)                          # the full flight converges
    assert res.converged and res.per_follower[0]['tail_error_max'] < sc.tolerance
    assert 'holds from t = ' in cs.certificate_text(cert)


@pytest.mark.parametrize('seed', [7, 8])
def test_early_stops_never_change_the_verdict(seed):
    """A flight stopped early as converged, flown on to the stated duration, converges and its
    error never again exceeds the bound the stop promised (tolerance * NOISE_FLOOR); one stopped
    as diverged does not converge. Random starts and eps, seeded."""
    rng = np.random.default_rng(seed)
    stops = []
    for _ in range(2):
        sc = _far(rng.uniform(-16, -2, 2), [1.0], duration=100.0, edges=((0, 1), (1, 2)))
        eps = float(rng.choice([0.5, 0.1, 0.05]))
        des = design(sc, eps)
        watch = cs.flight_watch(des)
        early = cs.simulate(des, stop=watch)
        full = cs.simulate(des)
        stops.append(early.stopped)
        assert early.converged == full.converged
        if early.stopped == 'converged':
            assert full.converged
            after = full.t > early.t_end
            assert full.error[after].max() < sc.tolerance * tuning.NOISE_FLOOR
        elif early.stopped == 'diverged':
            assert not full.converged
        else:
            assert early.converged == full.converged
    assert any(s is not None for s in stops)


def test_refine_bisects_to_the_stated_precision():
    sc = _far([-15.0], [0.3, 0.05], epsilon_refine=True, epsilon_rtol=0.3)
    result = cs.tune(sc)
    refined = [s for s in result.steps if s.refine]
    assert refined and result.chosen.ok
    above = result.rejected_larger
    assert above is not None and not above.ok and above.eps / result.eps - 1 <= 0.3
    assert 0.05 <= result.eps < 0.3 and all(not s.ok for s in result.steps if s.eps > result.eps)


def test_no_eps_message_says_what_was_seen_and_what_would_help():
    sc = _far([-15.0], [1.0, 0.5], duration=60.0)
    with pytest.raises(AssumptionError) as exc:
        cs.tune(sc)
    text = str(exc.value)
    assert 'grew from' in text and 'past the divergence bound' in text
    assert 'a smaller grid floor (control.epsilon_grid)' in text
    sc = _far([-3.0], [0.05], duration=20.0)
    with pytest.raises(AssumptionError) as exc:
        cs.tune(sc)
    text = str(exc.value)
    assert 'still shrinking' in text and 'a longer sim.duration' in text
