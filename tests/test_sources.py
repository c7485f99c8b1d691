"""Several sources in one plan: attitude states per (source, roll), slews timed by their
eigen-axis angle, and a validator that checks each scan against its own source."""

from __future__ import annotations

import numpy as np
import pytest

from tests.test_planner import NB, arrays, assert_optimal, tiny
from vlbisched.planning.greedy import greedy_result
from vlbisched.planning.planner import solve
from vlbisched.planning.problem import PlanProblem, PlanState, eigen_angle_deg, runs

# States: (A, roll 0), (A, roll 180), (B, roll 0). A roll flip takes 3 bins, a change of
# source 2 (a small angle on the sky) or 4 (to the flipped roll).
MATRIX = np.array([[0, 3, 2], [3, 0, 4], [2, 4, 0]])


def two_sources(a_bins: range, b_bins: range, **kw) -> PlanProblem:  # type: ignore[no-untyped-def]
    """Source A observable in ``a_bins`` at roll 0, B in ``b_bins``; one telescope row per
    source, a cell per data bin (A's cells 0.., B's from 100)."""
    a = arrays(n_rolls=3, n_tel=2)
    for b in a_bins:
        a.scan_ok[0, b] = a.link_ok[0, 0, b] = True
        a.visible[0, b] = a.long[0, b] = True
        a.cell[0, b] = b
    for b in b_bins:
        a.scan_ok[2, b] = a.link_ok[2, 0, b] = True
        a.visible[1, b] = a.long[1, b] = True
        a.cell[1, b] = 100 + b
    base = dict(
        roll_states=[0.0, 180.0, 0.0],
        telescopes=["T1", "T1"],
        weights=np.array([100, 100]),
        n_cells=200,
        sources=("A", "B"),
        state_source=(0, 0, 1),
        row_source=np.array([0, 1]),
        slew_matrix=MATRIX,
        source="A,B",
    )
    base.update(kw)
    return tiny(a, **base)


def test_the_plan_takes_both_sources_with_a_slew_of_its_pair() -> None:
    # A holds bins 0-9, B bins 12-23: scan A 0-9, a 2-bin slew in 10-11, scan B 12-23 gives
    # every cell of both, 22; either source alone gives 10 or 12.
    p = two_sources(range(10), range(12, NB))
    r = solve(p)
    assert_optimal(r, 22.0)
    d = r.plans[0]
    assert runs(d.slew) == [(10, 12)]
    assert d.roll[:10].tolist() == [0] * 10 and d.roll[12:].tolist() == [2] * 12
    alone = [solve(two_sources(range(10), range(0))), solve(two_sources(range(0), range(12, NB)))]
    assert [x.objective for x in alone] == [10.0, 12.0]


def test_a_source_change_waits_for_its_slew() -> None:
    # A holds 0-11 and B 12-23, no gap between: going from A to B costs the 2 bins of the
    # slew, taken from either side; 22 of the 24 cells.
    r = solve(two_sources(range(12), range(12, NB)))
    assert_optimal(r, 22.0)
    d = r.plans[0]
    (lo, hi), = runs(d.slew)
    assert hi - lo == 2
    # From roll 180 of A (carried in) to B the slew takes 4 bins.
    r = solve(two_sources(range(0), range(NB), state=PlanState(roll_deg=180.0, source="A")))
    d = r.plans[0]
    assert runs(d.slew) == [(0, 4)] and r.objective == NB - 4


def test_greedy_plans_several_sources_under_the_same_rules() -> None:
    p = two_sources(range(10), range(12, NB))
    g = greedy_result([p]).plans[0]
    assert g.scan[:10].all() and g.scan[12:].all()
    assert runs(g.slew) == [(10, 12)]


def test_state_labels_and_unknown_state_source() -> None:
    from vlbisched.errors import ScenarioError

    p = two_sources(range(10), range(12, NB))
    assert [p.state_label(i) for i in range(3)] == ["A roll 0", "A roll 180", "B roll 0"]
    assert p.roll_index(0.0, "b") == 2
    with pytest.raises(ScenarioError, match="not one of the plan's sources"):
        p.roll_index(0.0, "C")


def test_eigen_angles_of_rolls_and_sources() -> None:
    from vlbisched.core.attitude import Pointing, source_vector

    def at(ra: float, dec: float, roll: float) -> np.ndarray:
        axis = np.array([0.0, 1.0, 0.0])
        return Pointing(source_vector(ra, dec), np.radians([roll]), axis).matrix()[0]

    # A roll flip about the boresight is 180 deg; two sources on the equator 30 deg apart,
    # both with the roll reference north, differ by a 30 deg turn about the pole.
    assert eigen_angle_deg(at(10, 0, 0), at(10, 0, 180)) == pytest.approx(180.0, abs=1e-6)
    assert eigen_angle_deg(at(10, 0, 0), at(40, 0, 0)) == pytest.approx(30.0, abs=1e-9)
    assert eigen_angle_deg(at(10, 0, 0), at(10, 0, 90)) == pytest.approx(90.0, abs=1e-9)
