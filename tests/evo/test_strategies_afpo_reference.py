"""AFPO through the strategy interface gives exactly what AFPO gave before it (fixed, modular, retrain).

tests/data/afpo_v0_reference/ holds the histories, champions and final populations of three
`tvox` commands recorded at commit 339f878, before `evo/strategies/` existed (its record.py
lists the commands). The same commands now must give the same numbers, bit for bit.
"""
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from taichi_vox import cli
from taichi_vox.evo import RunDir

REF = Path(__file__).resolve().parent.parent / "data" / "afpo_v0_reference"
COMMON = ["--steps", "40", "--arch", "cpu"]


def _record():
    import importlib.util

    spec = importlib.util.spec_from_file_location("afpo_record", REF / "record.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def reference_runs(tmp_path_factory):
    """The recorded commands, run again now (CLI in-process)."""
    out = tmp_path_factory.mktemp("afpo_ref")
    rec = _record()
    for cmd in rec.COMMANDS:
        res = CliRunner().invoke(cli.main, [*cmd, *COMMON, "--out", str(out)], catch_exceptions=False)
        assert res.exit_code == 0, res.output
    res = CliRunner().invoke(cli.main, [*rec.RETRAIN, "--from-champions", str(out / "walker5-fixed"), *COMMON,
                                        "--out", str(out / "retrain")], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    return out, rec


@pytest.mark.parametrize("name", ["walker5-fixed/seed1", "walker5-fixed/seed2", "walker5-modular/seed1",
                                  "walker5-modular/seed2", "walker5-fixed-retrain-modular/seed1",
                                  "walker5-fixed-retrain-modular/seed2"])
def test_same_command_same_history_and_champion(reference_runs, name):
    out, rec = reference_runs
    run_dir = out / ("retrain/" + name if "retrain" in name else name)
    rd, ref = RunDir(run_dir), REF / name
    got = rd.read_history().drop(columns="wall_time")
    want = pd.read_csv(ref / "history.csv").astype(got.dtypes.to_dict())
    pd.testing.assert_frame_equal(got, want, check_exact=True)
    ch, want_ch = rd.read_champion(), json.loads((ref / "champion.json").read_text())
    assert ch.body.tolist() == want_ch["body"]
    assert float(ch.fitness).hex() == want_ch["fitness"]
    assert (ch.generation, ch.id) == (want_ch["generation"], want_ch["id"])
    with np.load(ref / "final.npz") as z:
        assert np.array_equal(ch.weights.numpy(), z["champion_weights"])
        state = rd.load_checkpoint()
        for key in ("bodies", "fitness", "ages", "ids"):
            assert np.array_equal(getattr(state, key), z[key]), key
    assert rec.weights_sha256(state.weights) == want_ch["population_weights_sha256"]
    assert rd.read_config().get("algorithm", "afpo") == "afpo"


# The same run's numbers written here as literals, so that no re-recording of the files above can
# hide a machine-dependent change: `tvox evolve --env walker --size 5 --controller modular --seeds 1-2
# --generations 4 --steps 40 --arch cpu`, seed 1, generations 0..4, recorded on an AMD Zen 5 (AVX-512)
# with the deterministic build; a Zen 3 without it had given 4.626870768427579 at generation 4.
MODULAR_SEED1 = {
    "best_fitness": ["0x1.283820e697b2bp+2", "0x1.283820e697b2bp+2", "0x1.283820e697b2bp+2", "0x1.2899c905f76dbp+2",
                     "0x1.290ae36350a16p+2"],
    "median_fitness": ["0x1.26804a828267cp+2", "0x1.26b66fbfd6012p+2", "0x1.26ce66e854af8p+2", "0x1.27f816f7b4ceap+2",
                       "0x1.281ea6924dc00p+2"],
    "material_entropy": ["0x1.c2c966948fc57p-1", "0x1.8d4daaa2fc1cfp-1", "0x1.797cb88b70138p-1",
                         "0x1.65e471445ad3fp-1", "0x1.683853fa2c74dp-1"],
}


def test_modular_history_equals_the_literals_on_any_cpu(reference_runs):
    out, _ = reference_runs
    got = RunDir(out / "walker5-modular" / "seed1").read_history()
    for column, want in MODULAR_SEED1.items():
        assert [float(v).hex() for v in got[column]] == want, column
