"""`tvox view`'s page data without a browser: track encoding, batched champion recording,
the runs and replays of a stored real grid, bad input, the notebook object and the live server."""
import json
import shutil
import threading
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from taichi_vox.analysis import view as V
from taichi_vox.analysis.runs import load_runs
from taichi_vox.cli import main
from taichi_vox.envs import get_world

GRID = Path(__file__).resolve().parents[1] / "data" / "grid_v0_1_0"


@pytest.fixture(scope="module")
def grid_copy(tmp_path_factory):
    out = tmp_path_factory.mktemp("view_grid") / "grid"
    shutil.copytree(GRID, out)
    return out


@pytest.fixture(scope="module")
def grid_data(grid_copy):
    return V.view_data(grid_copy)


def test_track_round_trip_within_half_a_quantum():
    rng = np.random.default_rng(1)
    x = rng.normal(0, 0.01, (40, 9, 2)).cumsum(axis=0) + rng.uniform(-3, 3, (1, 9, 2))
    text = V.encode_track(x)
    back = V.decode_track(text, 40, 9)
    assert np.abs(back - x).max() <= V.QUANTUM / 2 + 1e-12
    # points that do not move cost almost nothing (deflated runs of zero differences)
    still = np.zeros((50, 10, 2)) + 0.3
    assert len(V.encode_track(still)) < 0.1 * still.size
    assert np.allclose(V.decode_track(V.encode_track(still), 50, 10), 0.3)
    big = np.array([[[1e4, -1e4]]])  # 10^7 quanta: a multi-byte varint
    assert np.allclose(V.decode_track(V.encode_track(big), 1, 1), big)
    with pytest.raises(ValueError, match="expected"):
        V.decode_track(text, 41, 9)
    with pytest.raises(ValueError, match="frames, points, 2"):
        V.encode_track(np.zeros((3, 4)))


def test_record_trajectories_batch_equals_single_runs():
    """One batched recording of three bodies gives each body's single recording bit for bit."""
    from taichi_vox.evaluation import record_trajectories, record_trajectory

    bodies = [np.array([[3, 3, 3], [4, 0, 4], [4, 0, 4]]), np.array([[0, 3, 0], [2, 1, 2], [4, 4, 4]]),
              np.array([[3, 4], [4, 3]])]
    rec = record_trajectories(bodies, "walker", "fixed", steps=37, arch="cpu", every=5)
    assert rec.frame_steps.tolist() == [0, 5, 10, 15, 20, 25, 30, 35, 37]
    assert rec.robot.shape[:2] == (3, 9) and rec.world.shape[:2] == (3, 9)
    for i, b in enumerate(bodies):
        rob, ter, res = record_trajectory(b, "walker", "fixed", steps=37, arch="cpu")
        n = rec.robot_points[i]
        assert np.array_equal(rec.robot[i, :, :n], rob[rec.frame_steps])
        assert np.isnan(rec.robot[i, :, n:]).all()
        assert np.array_equal(rec.world[i], ter[rec.frame_steps])
        assert rec.result.fitness[i] == res.fitness[0]
    with pytest.raises(ValueError, match="every"):
        record_trajectories(bodies, "walker", "fixed", steps=5, arch="cpu", every=0)


def test_grid_page_data_has_every_run_and_a_faithful_replay(grid_copy, grid_data):
    runs = load_runs(grid_copy).runs
    rows = {r["run"]: r for r in grid_data["runs"]}
    assert set(rows) == set(runs["run"])
    for r in runs.itertuples():
        row = rows[r.run]
        assert row["seed"] == r.seed and row["champion_fitness"] == pytest.approx(r.champion_fitness, abs=1e-6)
        assert row["experiment"] == Path(r.path).parent.name and row["note"] is None
        rep = grid_data["replays"][row["replay"]]
        # the champion re-simulated in one batch per experiment scores exactly what evolution stored
        assert rep["fitness"] == pytest.approx(r.champion_fitness, abs=1e-9)
        assert rep["frames"] == len(rep["frame_steps"]) and rep["frame_steps"][-1] == 20
        track = V.decode_track(rep["track"], rep["frames"], rep["points"])
        assert track.shape == (rep["frames"], rep["points"], 2) and np.ptp(track[:, :, 0]) > 0
    assert grid_data["claims"] and not grid_data["transfer"]
    assert set(grid_data["worlds"]) == {"walker"} and grid_data["worlds"]["walker"]["dynamic"] == []
    page = V.render_page(grid_data)
    assert "__TVOX" not in page and "<script src" not in page and "http://" not in page.split("<script id")[0]
    assert json.loads(page.split('type="application/json">')[1].split("</script>")[0])["title"] == grid_data["title"]


def test_data_cannot_close_the_script_element():
    data = V._empty_data("</script><script>alert(1)</script>", ["<!-- & -->"])
    page = V.render_page(data)
    inline = page.split('type="application/json">')[1].split("</script>")[0]
    assert json.loads(inline)["notes"] == ["<!-- & -->"]
    assert "<title>&lt;/script&gt;" in page


def test_no_runs_is_one_line_and_writes_nothing(tmp_path):
    (tmp_path / "empty").mkdir()
    out = tmp_path / "page.html"
    for path in (tmp_path / "empty", tmp_path / "missing"):
        res = CliRunner().invoke(main, ["view", str(path), "--out", str(out)])
        assert res.exit_code == 1, res.output
        lines = [line for line in res.output.splitlines() if line.strip()]
        assert len(lines) == 1 and lines[0].startswith("Error: "), res.output
        assert not out.exists() and not list(tmp_path.glob("*.tmp"))
    with pytest.raises(V.ViewError, match="no run directories"):
        V.write_view(tmp_path / "empty", out)
    assert not out.exists()


def test_a_damaged_run_is_listed_with_a_note(tmp_path):
    grid = tmp_path / "grid"
    shutil.copytree(GRID, grid, ignore=shutil.ignore_patterns("checkpoint"))
    bad = grid / "coopt" / "walker5-modular" / "seed2"
    (bad / "history.parquet").write_bytes(b"not a parquet file")
    with pytest.warns(UserWarning, match="history.parquet"):
        data = V.view_data(grid, replays=False)
    damaged = [r for r in data["runs"] if r["note"]]
    assert len(damaged) == 1 and damaged[0]["run"] == str(bad.resolve())
    assert damaged[0]["experiment"] == "walker5-modular" and damaged[0]["seed"] == 2
    assert "history.parquet" in damaged[0]["note"]
    good = [r for r in data["runs"] if not r["note"]]
    assert len(good) == 7 and all(r["champion_fitness"] is not None for r in good)


def test_cli_writes_the_page_beside_the_runs(tmp_path):
    grid = tmp_path / "grid"
    shutil.copytree(GRID / "coopt" / "walker5-fixed", grid / "walker5-fixed")
    res = CliRunner().invoke(main, ["view", str(grid), "--every", "2"])
    assert res.exit_code == 0, res.output
    page = (grid / "view.html").read_text()
    data = json.loads(page.split('type="application/json">')[1].split("</script>")[0])
    assert len(data["runs"]) == 2 and len(data["replays"]) == 2
    assert data["replays"][0]["frame_steps"][:3] == [0, 2, 4]


def test_replay_html_for_notebooks():
    from taichi_vox.evaluation import record_trajectories

    bodies = [np.array([[3, 3], [4, 4]]), np.array([[4, 0, 4], [3, 3, 3]])]
    rec = record_trajectories(bodies, "bridge", "fixed", steps=30, arch="cpu", every=3)
    view = V.replay_html(bodies, list(rec.robot), "bridge", labels=["square", "arch"], fitness=rec.result.fitness,
                         world_trajectories=list(rec.world), frame_steps=rec.frame_steps)
    html = view._repr_html_()
    assert html.startswith("<iframe srcdoc=") and "sandbox=\"allow-scripts\"" in html
    data = json.loads(view.page.split('type="application/json">')[1].split("</script>")[0])
    assert data["replay_only"] and [r["label"] for r in data["replays"]] == ["square", "arch"]
    assert data["replays"][1]["frame_steps"][-1] == 30
    deck = V.decode_track(data["replays"][0]["world_track"], 11, len(data["worlds"]["bridge"]["dynamic"]))
    assert np.abs(deck - rec.world[0][:, ~np.array(get_world("bridge").terrain.fixed)]).max() <= V.QUANTUM / 2 + 1e-12
    with pytest.raises(ValueError, match="one trajectory per body"):
        V.replay_html(bodies, list(rec.robot)[:1])


def test_server_rebuilds_when_a_run_appears(tmp_path):
    root = tmp_path / "runs"
    shutil.copytree(GRID / "coopt" / "walker5-fixed" / "seed1", root / "walker5-fixed" / "seed1")
    server = V.ViewServer(root, port=0, interval=60, replays=False)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        def get(path):
            with urllib.request.urlopen(server.url + path, timeout=10) as r:
                return r.read().decode()

        assert json.loads(get("version"))["version"] == 1
        assert '"live":true' in get("") and '"live_version":1' in get("")
        assert server.rebuild() is False  # nothing changed
        shutil.copytree(GRID / "coopt" / "walker5-fixed" / "seed2", root / "walker5-fixed" / "seed2")
        assert server.rebuild() is True
        assert json.loads(get("version"))["version"] == 2
        assert len(json.loads(get("").split('type="application/json">')[1].split("</script>")[0])["runs"]) == 2
    finally:
        server.shutdown()
        thread.join(5)


def test_grid_stage_four_writes_the_page_beside_the_report(grid_copy):
    from taichi_vox.analysis.grid_outputs import grid_figures_and_report

    report = grid_figures_and_report(grid_copy)
    page = grid_copy / V.VIEW_NAME
    assert report.parent == page.parent and page.exists()
    data = json.loads(page.read_text().split('type="application/json">')[1].split("</script>")[0])
    assert len(data["runs"]) == 8 and len(data["replays"]) == 8 and data["claims"]
