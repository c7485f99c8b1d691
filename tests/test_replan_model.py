"""What a repair hands CP-SAT: the hint and the pinned models are the ones add_hint and
fixing a copy in every bin give, and the battery simulation is the bin-by-bin balance."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from ortools.sat.python import cp_model

from vlbisched.core.timeline import compute_timeline
from vlbisched.planning import planner
from vlbisched.planning.greedy import greedy_plan
from vlbisched.planning.problem import EnergyUnits, build_problem
from vlbisched.scenario import Scenario

from .conftest import DAY0


def test_the_hint_writer_writes_what_add_hint_writes() -> None:
    def model() -> tuple[cp_model.CpModel, list[Any]]:
        m = cp_model.CpModel()
        x, y = m.new_bool_var("x"), m.new_bool_var("y")
        n = m.new_int_var(0, 9, "n")
        m.add(x + y <= n)
        return m, [(x, True), (y.Not(), True), (n, 7), (x.Not(), False), (y, 0)]

    m1, pairs = model()
    for v, value in pairs:
        m1.add_hint(v, value)
    m2, pairs = model()
    out = planner._HintWriter()
    out.many([v for v, _ in pairs], [value for _, value in pairs])
    out.write(m2)
    assert str(m2.proto) == str(m1.proto)
    assert list(m2.proto.solution_hint.vars) == [0, 1, 2, 0, 1]
    assert list(m2.proto.solution_hint.values) == [1, 0, 7, 1, 0]


def _balance(e: EnergyUnits, roll: Any, scan: Any, data: Any, slew: Any, desat: Any) -> Any:
    """The battery bin by bin, as the CP-SAT model writes it."""
    soc = [e.soc0]
    for b in range(roll.size):
        supply = e.gen[:, b].min() if roll[b] < 0 else e.gen[roll[b], b]
        load = e.bus + e.observing * scan[b] + e.link * data[b]
        net = int(supply - load - e.slew * slew[b] - e.desat * desat[b])
        charge, drain = min(max(net, 0), e.max_in), max(-net, 0)
        soc.append(min(e.cap, (1000 * soc[-1] + e.eff_in * charge - e.eff_out * drain) // 1000))
    return np.array(soc, dtype=np.int64)


def test_the_battery_simulation_is_the_bin_by_bin_balance() -> None:
    rng = np.random.default_rng(7)
    for _ in range(50):
        nr, nb = int(rng.integers(1, 4)), int(rng.integers(0, 200))
        e = EnergyUnits(
            gen=rng.integers(0, 400, (nr, nb)),
            bus=int(rng.integers(0, 150)),
            observing=int(rng.integers(0, 150)),
            link=int(rng.integers(0, 150)),
            slew=int(rng.integers(0, 150)),
            desat=int(rng.integers(0, 150)),
            cap=int(rng.integers(5_000, 50_000)),
            floor=1_000,
            soc0=int(rng.integers(0, 50_000)),
            eff_in=int(rng.integers(850, 1000)),
            eff_out=int(rng.integers(1000, 1200)),
            max_in=int(rng.integers(0, 300)),
        )
        plan = (
            rng.integers(-1, nr, nb),
            rng.random(nb) < 0.5,
            rng.random(nb) < 0.4,
            rng.random(nb) < 0.2,
            rng.random(nb) < 0.1,
        )
        got = e.simulate(*plan)
        assert got.dtype == np.int64
        assert np.array_equal(got, _balance(e, *plan))


@pytest.fixture(scope="module")
def quarter_day(bhex: Scenario) -> Any:
    tl = compute_timeline(bhex, bhex.source("M87"), DAY0, 0.25)
    return build_problem([tl])


def test_a_repair_pins_the_models_fixing_a_copy_in_every_bin_gives(
    quarter_day: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    p = quarter_day
    fixed = p.n_bins // 2

    def hinted() -> tuple[cp_model.CpModel, list[Any], dict[int, int]]:
        m = cp_model.CpModel()
        mod = planner._Model(p, model=m)
        mod.build()
        planner._hint(mod, greedy_plan(p))
        return m, [mod], planner.hint_values(m)

    # Fixed one variable at a time: a copy in every bin and the battery's charge (the most
    # those decisions allow), then the model's prefix.
    m_old, models, values = hinted()
    per_bin = planner._bin_variables(models[0])
    check_old = m_old.clone()
    charge = [v.index for v in models[0].soc] if models[0].soc is not None else []
    for upto, target, more in ((len(per_bin), check_old, charge), (fixed, m_old, [])):
        for i in [i for indices in per_bin[:upto] for i in indices] + more:
            domain = target.proto.variables[i].domain
            domain[0] = domain[1] = values[i]

    solved: list[str] = []
    solve = cp_model.CpSolver.solve

    def spy(self: cp_model.CpSolver, model: cp_model.CpModel, *args: Any) -> Any:
        solved.append(str(model.proto))
        return solve(self, model, *args)

    monkeypatch.setattr(cp_model.CpSolver, "solve", spy)
    m_new, models, values = hinted()
    assert planner._pin(m_new, models, values, fixed, p.settings)
    assert solved == [str(check_old.proto)]
    assert str(m_new.proto) == str(m_old.proto)
    # The prefix is pinned, the rest free.
    variables = m_new.proto.variables
    first = planner._bin_variables(models[0])
    assert all(variables[i].domain[0] == variables[i].domain[1] for i in first[0])
    assert any(variables[i].domain[0] != variables[i].domain[1] for i in first[-1])


def test_the_least_start_is_the_least_charge_from_which_the_floor_holds() -> None:
    # Against every start, on random batteries and net supplies: some no start holds,
    # some every start holds, and the charge is monotone in where it starts.
    rng = np.random.default_rng(5)
    for _ in range(300):
        cap = int(rng.integers(50, 400))
        e = EnergyUnits(
            gen=np.zeros((1, 1), np.int64),
            bus=0,
            observing=0,
            link=0,
            slew=0,
            desat=0,
            cap=cap,
            floor=int(rng.integers(0, cap // 2)),
            soc0=0,
            eff_in=int(rng.integers(850, 1001)),
            eff_out=int(rng.integers(1000, 1200)),
            max_in=int(rng.integers(0, 60)),
        )
        nets = rng.integers(-60, 80, int(rng.integers(0, 12))).tolist()
        holds = [
            min(e.charge_from(s, nets)[1:], default=e.floor) >= e.floor for s in range(cap + 1)
        ]
        least = holds.index(True) if any(holds) else cap + 1
        assert e.least_start(nets) == least
        assert all(holds[least:])
