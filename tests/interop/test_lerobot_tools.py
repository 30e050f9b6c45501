"""`fluxvla dataset validate | stats --recompute | convert` on datasets built in Python
(tests/interop/test_lerobot_frames.py layout) and recorded by our writer."""
import json
import subprocess

import numpy as np
import pytest

from conftest import BUILD_DIR

pq = pytest.importorskip("pyarrow.parquet")
pytest.importorskip("av")

import test_lerobot_frames as frames_case  # noqa: E402  (the Python-built datasets)


@pytest.fixture(scope="module")
def write_tool():
    path = BUILD_DIR / "tests" / "data" / "lerobot_write_tool"
    if not path.exists():
        pytest.skip(f"lerobot_write_tool not built at {path}")
    return path


def test_validate_accepts_python_built_datasets(tmp_path, run_fluxvla):
    for name, build in [("v21", frames_case.build_v21), ("v30", frames_case.build_v30)]:
        root = tmp_path / name
        build(root)
        report = json.loads(run_fluxvla("dataset", "validate", root, "--json").stdout)
        assert report["ok"], report["problems"]
        assert report["frames_checked"] == sum(frames_case.LENGTHS)


def test_validate_reports_every_problem(tmp_path, run_fluxvla):
    root = tmp_path / "ds"
    frames_case.build_v21(root)
    (root / "videos/chunk-000/observation.images.top/episode_000000.mp4").unlink()   # missing video
    data = root / "data/chunk-000/episode_000001.parquet"
    data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])                    # truncated parquet
    table = pq.read_table(root / "data/chunk-000/episode_000002.parquet")
    ts = table.column("timestamp").to_numpy().copy()
    ts[3:] += 1.0
    import pyarrow as pa
    pq.write_table(table.set_column(table.schema.get_field_index("timestamp"), "timestamp", pa.array(ts)),
                   root / "data/chunk-000/episode_000002.parquet")                    # timestamp gap
    proc = run_fluxvla("dataset", "validate", root, "--json", check=False)
    assert proc.returncode == 1
    problems = json.loads(proc.stdout)["problems"]
    text = "\n".join(p["where"] + ": " + p["what"] for p in problems)
    assert "episode_000000.mp4" in text and "missing" in text
    assert "episode 1" in text and ("truncated" in text or "PAR1" in text)
    assert "episode 2" in text and "frames 2 and 3" in text
    assert len(problems) >= 3


def test_validate_names_unknown_dtype(tmp_path, run_fluxvla):
    root = tmp_path / "ds"
    frames_case.build_v21(root)
    info = json.loads((root / "meta/info.json").read_text())
    info["features"]["observation.state"]["dtype"] = "complex128"
    (root / "meta/info.json").write_text(json.dumps(info))
    proc = run_fluxvla("dataset", "validate", root, check=False)
    assert proc.returncode == 1 and "features.observation.state.dtype" in proc.stdout + proc.stderr


def test_stats_recompute_matches_what_the_writer_stored(tmp_path, write_tool, run_fluxvla):
    root = tmp_path / "ds"
    subprocess.run([str(write_tool), str(root), "v3.0", "3"], check=True)
    out = json.loads(run_fluxvla("dataset", "stats", root, "--recompute", "--json").stdout)
    for key in ["observation.state", "action", "timestamp", "index"]:
        diffs = out[key]["max_abs_diff_vs_recomputed"]
        for stat in ["min", "max", "mean", "std", "count"]:
            assert diffs[stat] < 1e-9, (key, stat, diffs)


def test_convert_v21_to_v30_is_lossless_and_back(tmp_path, run_fluxvla):
    src = tmp_path / "v21"
    frames_case.build_v21(src)
    dst = tmp_path / "v30"
    run_fluxvla("dataset", "convert", src, dst, "--to", "v3.0")
    info = json.loads(run_fluxvla("dataset", "info", dst, "--json").stdout)
    assert info["codebase_version"] == "v3.0" and info["total_frames"] == sum(frames_case.LENGTHS)
    assert info["tasks"] == ["pick", "place"]
    for e in range(len(frames_case.LENGTHS)):
        a = (src / f"data/chunk-000/episode_{e:06d}.parquet").read_bytes()
        b = (dst / f"data/chunk-000/file-{e:03d}.parquet").read_bytes()
        assert a == b
        assert (src / f"videos/chunk-000/observation.images.top/episode_{e:06d}.mp4").read_bytes() == \
               (dst / f"videos/observation.images.top/chunk-000/file-{e:03d}.mp4").read_bytes()
    src_stats = json.loads(run_fluxvla("dataset", "info", src, "--json").stdout)["stats"]
    assert info["stats"]["observation.state"]["mean"] == pytest.approx(src_stats["observation.state"]["mean"])
    for root in [src, dst]:
        out = tmp_path / ("out_" + root.name)
        run_fluxvla("dataset", "frames", root, "--episode", 1, "--frames", "0,13", "--save-dir", out)
    for key in ["observation.state", "observation.images.top", "index"]:
        np.testing.assert_array_equal(np.load(tmp_path / "out_v21" / f"{key}.npy"), np.load(tmp_path / "out_v30" / f"{key}.npy"))
    back = tmp_path / "back"
    run_fluxvla("dataset", "convert", dst, back, "--to", "v2.1")
    assert json.loads(run_fluxvla("dataset", "validate", back, "--json").stdout)["ok"]


def test_convert_refuses_packed_v30_to_v21(tmp_path, run_fluxvla):
    src = tmp_path / "packed"
    frames_case.build_v30(src)  # one shared data file and one concatenated video
    proc = run_fluxvla("dataset", "convert", src, tmp_path / "out", "--to", "v2.1", check=False)
    assert proc.returncode == 1 and "not implemented" in proc.stderr and "episode 1" in proc.stderr


def test_wall_clock_timestamps_block_frames_but_not_statistics(tmp_path, run_fluxvla):
    # A v2.1 dataset recorded with wall-clock timestamps (jittered around k/fps by up to 8 ms, as a
    # real recorder stamps frames): reading frames refuses it with LeRobot's default tolerance and
    # says how to read it; statistics (which do not depend on timestamps) are computed anyway,
    # and a larger --tolerance-s reads the frames.
    pa = pytest.importorskip("pyarrow")
    frames_case.build_v21(tmp_path)
    rng = np.random.default_rng(0)
    for e, n in enumerate(frames_case.LENGTHS):
        path = tmp_path / f"data/chunk-000/episode_{e:06d}.parquet"
        table = pq.read_table(path)
        ts = (np.arange(n) / frames_case.FPS + rng.uniform(-0.008, 0.008, n)).clip(0).astype(np.float32)
        pq.write_table(table.set_column(table.schema.get_field_index("timestamp"), "timestamp", pa.array(ts)), path)
    proc = run_fluxvla("dataset", "frames", tmp_path, "--episode", 1, "--frames", "0", check=False)
    assert proc.returncode == 1 and "--tolerance-s" in proc.stderr and "data.dataset.tolerance_s" in proc.stderr
    out = json.loads(run_fluxvla("dataset", "stats", tmp_path, "--recompute", "--json").stdout)
    state = np.concatenate([pq.read_table(tmp_path / f"data/chunk-000/episode_{e:06d}.parquet")
                            .column("observation.state").to_numpy(zero_copy_only=False).tolist()
                            for e in range(len(frames_case.LENGTHS))]).astype(np.float64)
    # The printed difference is |stored - recomputed| per statistic: recomputed from every frame.
    stored = np.array(out["observation.state"]["mean"])
    np.testing.assert_allclose(out["observation.state"]["max_abs_diff_vs_recomputed"]["mean"],
                               np.abs(stored - state.mean(0)).max(), rtol=1e-9)
    run_fluxvla("dataset", "frames", tmp_path, "--episode", 1, "--frames", "0,5", "--tolerance-s", "0.02",
                "--save-dir", tmp_path / "frames")
    assert (tmp_path / "frames").is_dir()
