import numpy as np
import pytest

from vaserender.errors import ParameterError
from vaserender import io
from vaserender.core.evaluate import evaluate
from vaserender.search.ga import EvolutionParams, crossover, evolve, mutate, select
from vaserender.core.genotype import BREAK_HIGH, BREAK_LOW, Genotypes, sample
from vaserender.core.profile import profiles
from vaserender.core.scores import FINAL, FIRST

TABLE = io.load_standardisation()


def test_reproducible_from_one_seed():
    params = EvolutionParams(method="final", generations=15)
    a = evolve(np.random.default_rng(5), params=params, weights=FINAL, standardisation=TABLE)
    b = evolve(np.random.default_rng(5), params=params, weights=FINAL, standardisation=TABLE)
    c = evolve(np.random.default_rng(6), params=params, weights=FINAL, standardisation=TABLE)
    assert a.population == b.population and np.array_equal(a.best, b.best)
    assert a.weights == b.weights
    assert not a.population == c.population


def test_params_count_the_evaluations_a_run_makes():
    params = EvolutionParams(method="final", population=6, children_per_parent=2, generations=4)
    result = evolve(np.random.default_rng(1), params=params, weights=FINAL, standardisation=TABLE)
    assert params.evaluations == result.evaluations == 6 + 4 * 2 * 6


@pytest.mark.parametrize("method, weights", [("first", FIRST), ("final", FINAL), ("birkhoff", FIRST)])
def test_evolution_improves_and_sorts(method, weights):
    params = EvolutionParams(method=method, generations=40)
    r = evolve(np.random.default_rng(1), params=params, weights=weights, standardisation=TABLE)
    assert len(r.population) == 20 and r.best.shape == (41,)
    assert r.best[-1] > r.best[0] and r.mean[-1] > r.mean[0]
    assert np.all(np.diff(r.fitness) <= 0)  # best first
    assert r.evaluations >= 20 + 40 * 60
    assert (profiles(r.population).max_radius <= 2).all()  # the -40 penalty weeds out wide vases
    assert np.array_equal(r.fitness, r.evaluation.fitness(method))  # each vase keeps the record it was scored with


def test_final_method_draws_few_points_weight_per_run():
    params = EvolutionParams(method="final", generations=0, few_points_base=0.3, few_points_spread=0.5)
    ws = {evolve(np.random.default_rng(s), params=params, weights=FINAL, standardisation=TABLE).weights.get("few_points")
          for s in range(5)}
    assert len(ws) == 5 and all(-2 < w < 2.6 for w in ws)
    fixed = EvolutionParams(method="final", generations=0, few_points_spread=0.0)
    w = evolve(np.random.default_rng(0), params=fixed, weights=FINAL, standardisation=TABLE).weights
    assert w.get("few_points") == 0.1


def test_final_method_turns_nearly_every_vase_right_way_up():
    """SPEC §6: the pool-wide flip leaves 2–4 of 20 with O < 0 (the original's re-run).

    Measured with measure version 2 over seeds 0–59: 3.12 of 20 on average (15.6 %),
    48 of 60 runs with 2–4, best vase upright in 58. Over any 10 seeds the mean moves
    by about 0.3 vases (seeds 0–9: 3.6), so the run is judged over 30. Flipping
    children only leaves about half of the population upside down.
    """
    counts, best_upright = [], 0
    for seed in range(30):
        r = evolve(np.random.default_rng(seed), params=EvolutionParams(method="final"), weights=FINAL,
                   standardisation=TABLE)
        o = r.evaluation.upright.orientation
        counts.append(int((o < 0).sum()))
        best_upright += bool(o[0] >= 0)
    counts = np.array(counts)
    assert counts.mean() <= 3.5  # 17.5 % of 20; the original's 2–4 centres on 15 %
    assert ((counts >= 2) & (counts <= 4)).mean() >= 0.7
    assert best_upright >= 27


def test_final_method_turns_over_parents_too():
    """Parents with O < 0 that rejoin the pool are turned over, not only the new children."""
    good = evolve(np.random.default_rng(4), params=EvolutionParams(method="final", generations=30),
                  weights=FINAL, standardisation=TABLE).population
    upside_down = good.flip()
    before = evaluate(upside_down, weights=FINAL, standardisation=TABLE)
    assert (before.upright.orientation < 0).mean() > 0.5
    params = EvolutionParams(method="final", generations=1, flip=0.0, orientation_flip=1.0, few_points_spread=0.0)
    r = evolve(np.random.default_rng(0), params=params, weights=FINAL, standardisation=TABLE, initial=upside_down)
    up, down = r.evaluation.upright.orientation, r.evaluation.inverted.orientation
    assert ((up >= 0) | (down < 0)).all()  # every pool member with O < 0 was turned
    kept = {gid for gid in r.population.ids()}
    returned = [gid for gid, o in zip(good.ids(), before.upright.orientation) if o < 0 and gid in kept]
    assert returned  # parents came back, turned right way up, keeping their records


def test_turned_vases_keep_their_style_score_and_the_first_method_turns_none():
    def drift(method, weights):
        params = EvolutionParams(method=method, generations=20, orientation_flip=1.0)
        r = evolve(np.random.default_rng(2), params=params, weights=weights, standardisation=TABLE)
        fresh = evaluate(r.population, weights=r.weights, standardisation=TABLE)
        return float(np.abs(fresh.upright.style - r.evaluation.upright.style).max())

    # The final method's turned vases keep the style score of the vase they were scored as,
    # which differs from measuring the turned genotype afresh (SPEC §4); the first method
    # leaves orientation to mutation, so every record is the vase as stored.
    assert drift("final", FINAL) > 1e-6
    assert drift("first", FIRST) < 1e-9


def test_crossover_splices_low_and_high_genes():
    rng = np.random.default_rng(0)
    one = Genotypes(x=np.zeros((500, 5)), breaks=np.tile([5, 20, 40], (500, 1)))
    two = Genotypes(x=np.ones((500, 5)), breaks=np.zeros((500, 3), int))
    child = crossover(rng, one, two)
    from_one = child.x == 0
    # From parent 1 exactly where u*g > 1.5: a suffix of the genes.
    assert np.all(np.diff(from_one.astype(int), axis=1) >= 0)
    assert not from_one[:, 0].any()  # u*1 > 1.5 never holds
    assert np.array_equal(child.breaks != 0, from_one[:, 1:4])


def test_mutation_keeps_breaks_in_range_and_rates_match():
    rng = np.random.default_rng(0)
    g = sample(rng, 20000)
    params = EvolutionParams()
    m = mutate(rng, g, params)
    changed = m.x != g.x
    assert changed.mean() == pytest.approx(0.2, abs=0.01)
    present = m.breaks != 0
    assert np.all(~present | ((m.breaks >= BREAK_LOW) & (m.breaks <= BREAK_HIGH)))
    appear = (g.breaks == 0) & present
    assert appear.sum() / (g.breaks == 0).sum() == pytest.approx(0.05, abs=0.01)


def test_selection_penalises_near_duplicates():
    radii = np.zeros((4, 50))
    radii[1] += 0.01  # D = 0.5 to vase 0
    radii[2] += 1.0  # D = 50
    radii[3] += 0.02
    fit = np.array([1.0, 0.99, 0.5, 0.98])
    chosen = select(fit, radii, count=2, threshold=10.0, rule="scaled")
    assert chosen.tolist() == [0, 2]  # 1 and 3 lose (10 - D)/10 ≈ 0.95 and 0.9
    chosen = select(fit, radii, count=2, threshold=0.0, rule="scaled")
    assert chosen.tolist() == [0, 1]


def test_invalid_parameters_are_rejected():
    with pytest.raises(ParameterError, match="unknown method"):
        EvolutionParams(method="random")
    with pytest.raises(ParameterError, match="gene_mutation is a probability"):
        EvolutionParams(gene_mutation=1.5)
    with pytest.raises(ParameterError, match="max_radius must be > 0"):
        EvolutionParams(max_radius=0.0)


def test_lifting_the_radius_rule_lets_vases_grow_wide():
    """SPEC §10: without the radius-2 rule vases grow wide; with it none passes the limit."""
    kept = evolve(np.random.default_rng(3), params=EvolutionParams(method="first", generations=40),
                  weights=FINAL, standardisation=TABLE)
    lifted = evolve(np.random.default_rng(3), params=EvolutionParams(method="first", generations=40, max_radius=None),
                    weights=FINAL, standardisation=TABLE)
    assert (kept.evaluation.max_radius <= 2).all()
    assert lifted.evaluation.max_radius[0] > 4
    assert np.array_equal(lifted.fitness, lifted.evaluation.fitness("first", limit=None))  # no -40 anywhere
    assert (lifted.fitness > -40).all() and lifted.params.to_dict()["max_radius"] is None


def test_evaluate_refuses_a_standardisation_of_another_measure_version():
    from vaserender.errors import WeightsError

    g = sample(np.random.default_rng(0), 3)
    with pytest.raises(WeightsError, match=r"measure version 1, but vaserender measures with version 2.*calibrate"):
        evaluate(g, weights=FINAL, standardisation=io.load_standardisation(1))
    assert len(evaluate(g, weights=FINAL, standardisation=TABLE)) == 3
