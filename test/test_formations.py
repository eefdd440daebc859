"""Formation templates: transform (20), the slot feasibility test and the agreement rule."""
import numpy as np
import pytest

from zeppelin_swarm.planning.formations import (Formations, Template, choose, fits, shifted_output,
                                                slot_positions)
from zeppelin_swarm.planning.intersection import Polytope

SQUARE = Template('square', np.array([[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]]))
LINE = Template('line', np.array([[-0.45, 0.0], [-0.15, 0.0], [0.15, 0.0], [0.45, 0.0]]))
FORMS = Formations([SQUARE, LINE])


def box(lo, hi):
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return Polytope(np.vstack([np.eye(2), -np.eye(2)]), np.concatenate([hi, -lo]))


def test_transform_20_is_consensus_on_the_shifted_output():
    p0 = np.array([1.0, 2.0])
    slots = slot_positions(SQUARE.offsets, p0)
    # agents exactly on their slots have shifted outputs equal to the leader output
    assert np.allclose(shifted_output(slots, SQUARE.offsets), p0)


@pytest.mark.parametrize('radius', [0.0, 0.1])
def test_fits_is_every_inflated_slot_inside(radius):
    corridor = box([0.0, -0.5], [10.0, 0.5])          # 1 m wide, along x
    rng = np.random.default_rng(0)
    for _ in range(200):
        p0 = rng.uniform([-1, -1], [11, 1])
        for t in FORMS.templates:
            slots = slot_positions(t.offsets, p0)
            inside = np.all((slots - radius >= [0.0, -0.5]) & (slots + radius <= [10.0, 0.5]))
            assert fits(t.offsets, corridor, p0, radius) == inside


def test_square_does_not_fit_a_narrow_corridor_but_the_line_does():
    narrow = box([0.0, -0.25], [10.0, 0.25])
    assert FORMS.fits_all(narrow, [5.0, 0.0], 0.1) == (False, True)
    assert FORMS.fits_all(box([0, -2], [10, 2]), [5.0, 0.0], 0.1) == (True, True)


def test_agreement_rule():
    # keep the current template while it fits
    assert choose(FORMS, 'line', (True, True), streak=(1, 5)) == 'line'
    # ... unless the higher-priority one has fitted long enough
    assert choose(FORMS, 'line', (True, True), streak=(2, 5), upgrade_hold=2) == 'square'
    # current does not fit: highest-priority that fits
    assert choose(FORMS, 'square', (False, True), streak=(0, 1)) == 'line'
    assert choose(FORMS, 'line', (True, False), streak=(1, 0)) == 'square'
    # nothing fits: individual navigation
    assert choose(FORMS, 'square', (False, False)) is None
    # from individual: highest-priority that fits
    assert choose(FORMS, None, (False, True)) == 'line'
    assert choose(FORMS, None, (True, True)) == 'square'


def test_templates_are_validated():
    with pytest.raises(ValueError):
        Formations([SQUARE, Template('square', LINE.offsets)])
    with pytest.raises(ValueError):
        Formations([SQUARE, Template('tri', SQUARE.offsets[:3])])
    assert FORMS.names == ('square', 'line') and FORMS.index('line') == 1
