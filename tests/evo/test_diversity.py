"""Diversity columns: hand-made populations with values worked out by hand, and the columns a
real run writes (fresh, resumed, and resumed from a run written before the columns existed)."""
import math

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from taichi_vox import cli
from taichi_vox.evo import EvolutionConfig, RunDir, run_evolution
from taichi_vox.evo.diversity import (cell_entropy, distinct_bodies, material_entropy, mean_pairwise_hamming,
                                      oldest_front_age, pairwise_hamming, population_diversity)
from taichi_vox.evo.selection import best_order
from taichi_vox.evo.storage import DIVERSITY_COLUMNS, HISTORY_COLUMNS

BODY = np.array([[0, 0, 0], [4, 0, 4], [3, 3, 3]])


def stack(*bodies):
    return np.stack([np.asarray(b) for b in bodies])


# ------------------------------------------------------------------ hand-made populations

def test_identical_bodies_have_no_diversity():
    pop = stack(*[BODY] * 6)
    assert mean_pairwise_hamming(pop) == 0.0
    assert distinct_bodies(pop) == 1
    assert material_entropy(pop) == 0.0
    assert np.array_equal(cell_entropy(pop), np.zeros((3, 3)))


def test_one_body_has_no_diversity():
    assert mean_pairwise_hamming(BODY[None]) == 0.0
    assert distinct_bodies(BODY[None]) == 1 and material_entropy(BODY[None]) == 0.0


def test_all_materials_everywhere():
    """Five 2x2 bodies, body k all material k: every pair differs at all 4 cells (d = 1), each
    cell holds each material once (p = 1/5, H = log2 5 bits)."""
    pop = stack(*[np.full((2, 2), k) for k in range(5)])
    assert mean_pairwise_hamming(pop) == 1.0
    assert distinct_bodies(pop) == 5
    assert material_entropy(pop) == pytest.approx(math.log2(5), abs=1e-12)


def test_one_rigid_cell_each():
    """Four 2x2 bodies, each rigid at a different cell and empty elsewhere: every pair differs at
    2 of 4 cells (d = 1/2); each cell is rigid in 1 body of 4:
    H = -(1/4 log2 1/4 + 3/4 log2 3/4) = 2 - (3/4) log2 3 = 0.8112781... bits."""
    pop = np.zeros((4, 2, 2), dtype=int)
    for k in range(4):
        pop[k].flat[k] = 1
    assert np.array_equal(pairwise_hamming(pop), 2 * (1 - np.eye(4, dtype=int)))
    assert mean_pairwise_hamming(pop) == 0.5
    assert distinct_bodies(pop) == 4
    assert material_entropy(pop) == pytest.approx(2 - 0.75 * math.log2(3), abs=1e-12)
    assert material_entropy(pop) == pytest.approx(0.8112781244591328, abs=1e-12)


def test_duplicates_and_material_by_material():
    """A, A, B with A = [[1, 3]], B = [[1, 4]] (only the actuator's direction differs):
    pairs (A,A) 0, (A,B) 1/2, (A,B) 1/2 -> mean 1/3; 2 distinct; cell 0 entropy 0, cell 1 has
    p = (2/3, 1/3): H = log2 3 - 2/3 -> mean over the 2 cells (log2 3 - 2/3) / 2."""
    a, b = np.array([[1, 3]]), np.array([[1, 4]])
    pop = stack(a, a, b)
    assert mean_pairwise_hamming(pop) == pytest.approx(1 / 3, abs=1e-15)
    assert distinct_bodies(pop) == 2
    np.testing.assert_allclose(cell_entropy(pop), [[0.0, math.log2(3) - 2 / 3]], atol=1e-12)
    assert material_entropy(pop) == pytest.approx((math.log2(3) - 2 / 3) / 2, abs=1e-12)


def test_cells_are_compared_in_place():
    """No alignment is done: bodies are compared as stored (evo stores them shifted bottom-left)."""
    pop = stack([[1, 0], [0, 0]], [[0, 0], [1, 0]])
    assert mean_pairwise_hamming(pop) == 0.5 and distinct_bodies(pop) == 2


def test_oldest_front_member():
    """fitness (5, 7, 6, 7, 3), ages (0, 4, 2, 6, 9): the front is {0 (5, age 0), 2 (6, age 2),
    1 (7, age 4)}; 3 is dominated by 1 (same fitness, younger), 4 (the oldest overall) by all."""
    fitness, ages, ids = [5.0, 7.0, 6.0, 7.0, 3.0], [0, 4, 2, 6, 9], [0, 1, 2, 3, 4]
    assert oldest_front_age(fitness, ages, ids) == 4
    # the oldest front member is the best individual (see the docstring): best_age
    assert ages[int(best_order(fitness, ages, ids)[0])] == 4
    # a tie in fitness and age: the newer one dominates, the age is the same
    assert oldest_front_age(fitness + [7.0], ages + [4], ids + [5]) == 4
    # equal fitness: only the youngest is on the front
    assert oldest_front_age([2.0, 2.0, 2.0], [3, 1, 2], [0, 1, 2]) == 1
    # a fitter old individual on the front: its age
    assert oldest_front_age([1.0, 9.0], [0, 12], [0, 1]) == 12


def test_population_diversity_names_the_history_columns():
    d = population_diversity(stack(BODY, BODY), [1.0, 2.0], [0, 3], [0, 1])
    assert list(d) == list(DIVERSITY_COLUMNS)
    assert d == {"mean_hamming": 0.0, "distinct_bodies": 1, "material_entropy": 0.0, "oldest_front_age": 3}
    assert not set(DIVERSITY_COLUMNS) & set(HISTORY_COLUMNS)


@pytest.mark.parametrize("bad", [np.zeros((3, 3)), np.zeros((0, 3, 3)), np.zeros((2, 3, 3, 1))])
def test_not_a_body_stack(bad):
    with pytest.raises(ValueError, match="stack of equal-size"):
        mean_pairwise_hamming(bad)


# ------------------------------------------------------------------ columns of real runs

def check_columns(h: pd.DataFrame, population: int, n_materials: int = 5):
    assert set(DIVERSITY_COLUMNS) <= set(h.columns)
    assert h[list(DIVERSITY_COLUMNS)].notna().all().all()
    assert h["mean_hamming"].between(0, 1).all()
    assert h["distinct_bodies"].between(1, population).all()
    assert (h["distinct_bodies"] == h["distinct_bodies"].round()).all()
    assert h["material_entropy"].between(0, math.log2(min(n_materials, population)) + 1e-12).all()
    assert (h["oldest_front_age"] == h["best_age"]).all()  # the same number by construction


def test_fake_run_columns_match_the_checkpoint(tmp_path, fake_evaluate, fake_spec):
    c = EvolutionConfig(env="walker", size=5, controller="modular", generations=10, seeds=(1,),
                        checkpoint_every=5, arch="cpu")
    r = run_evolution(c, [tmp_path / "r"], evaluate=fake_evaluate, controller_spec=fake_spec)[0]
    h = RunDir(r.run_dir).read_history()
    check_columns(h, 16)
    assert h["generation"].tolist() == list(range(11))
    assert h["oldest_front_age"].iloc[0] == 0  # generation 0: every age is 0
    assert h["distinct_bodies"].iloc[0] == 16  # 16 random bodies
    last = population_diversity(r.bodies, r.fitness, r.ages, r.ids)
    assert h.iloc[-1][list(DIVERSITY_COLUMNS)].to_dict() == pytest.approx(last)


def test_resume_of_a_run_written_before_the_columns(tmp_path, fake_evaluate, fake_spec):
    """A run without diversity columns resumes: its old rows stay NaN, new rows are recorded
    and equal those of the same run made straight."""
    c = EvolutionConfig(env="walker", size=5, controller="modular", generations=8, seeds=(1,),
                        checkpoint_every=4, arch="cpu")
    full = run_evolution(c, [tmp_path / "full"], evaluate=fake_evaluate, controller_spec=fake_spec)[0]
    d = tmp_path / "old"
    run_evolution(c.replace(generations=4), [d], evaluate=fake_evaluate, controller_spec=fake_spec)
    path = d / RunDir.HISTORY
    pd.read_parquet(path).drop(columns=list(DIVERSITY_COLUMNS)).to_parquet(path, index=False)
    old = RunDir(d).read_history()
    assert old[list(DIVERSITY_COLUMNS)].isna().all().all()  # read as "not recorded"
    resumed = run_evolution(c, [d], evaluate=fake_evaluate, controller_spec=fake_spec)[0]
    h = RunDir(d).read_history()
    div = list(DIVERSITY_COLUMNS)
    assert h.loc[h.generation <= 4, div].isna().all().all()
    pd.testing.assert_frame_equal(h.loc[h.generation > 4, div], full.history.loc[full.history.generation > 4, div])
    pd.testing.assert_frame_equal(h.drop(columns=div + ["wall_time"]),
                                  full.history.drop(columns=div + ["wall_time"]))
    assert np.array_equal(resumed.bodies, full.bodies)


@pytest.mark.slow
def test_tiny_tvox_evolve_records_diversity(tmp_path):
    args = ["evolve", "--env", "walker", "--size", "4", "--controller", "fixed", "--seeds", "1-2",
            "--generations", "3", "--out", str(tmp_path), "--checkpoint-every", "1", "--population", "6",
            "--arch", "cpu", "--steps", "20"]
    res = CliRunner().invoke(cli.main, args, catch_exceptions=False)
    assert res.exit_code == 0, res.output
    for seed in (1, 2):
        rd = RunDir(tmp_path / "walker4-fixed" / f"seed{seed}")
        h = pd.read_parquet(rd.file(RunDir.HISTORY))
        assert list(h.columns) == list(HISTORY_COLUMNS) + list(DIVERSITY_COLUMNS)
        check_columns(h, 6)
        assert h["generation"].tolist() == [0, 1, 2, 3]
        assert h["distinct_bodies"].iloc[0] == 6
        st = rd.load_checkpoint()
        want = population_diversity(st.bodies, st.fitness, st.ages, st.ids)
        assert h.iloc[-1][list(DIVERSITY_COLUMNS)].to_dict() == pytest.approx(want)
