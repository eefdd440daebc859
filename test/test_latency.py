"""Latency compensation e^{S tau} of (1): the cached-factor propagator equals expm."""
import numpy as np
import pytest
import scipy.linalg as sla

from zeppelin_swarm.core.latency import Propagator
from zeppelin_swarm.core.models import uav_leader


@pytest.mark.parametrize('S', [np.array([[0.0, 0.5], [-0.5, 0.0]]), uav_leader(3)[0],
                               np.array([[0.0, 40.0], [-40.0, -1.0]])],
                         ids=['oscillator', 'uav3', 'fast'])
def test_propagator_equals_expm(S):
    rng = np.random.default_rng(0)
    prop = Propagator(S, horizon=0.5)
    for tau in np.concatenate([rng.uniform(-0.01, 0.5, 40), [0.0, prop.h, 3 * prop.h, 0.9]]):
        eta = rng.normal(size=S.shape[0])
        exact = sla.expm(S * tau) @ eta
        assert np.allclose(prop(eta, tau), exact, rtol=1e-9, atol=1e-9 * np.abs(eta).max()), tau
