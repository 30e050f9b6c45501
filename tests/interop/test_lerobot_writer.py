"""Datasets our LeRobotDatasetWriter records, checked in Python against the format spec
(formats/lerobot.md) with pyarrow, PyAV and numpy: files and metadata keys, column dtypes and
values, `huggingface` features, AV1 yuv420p videos with one frame per row at 1/fps, exact
per-episode statistics and pooled dataset statistics; then read back by our reader."""
import json
import subprocess

import numpy as np
import pytest

from conftest import BUILD_DIR

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")
av = pytest.importorskip("av")

EPISODES = 3
FPS = 30


@pytest.fixture(scope="module")
def write_tool():
    path = BUILD_DIR / "tests" / "data" / "lerobot_write_tool"
    if not path.exists():
        pytest.skip(f"lerobot_write_tool not built at {path}")
    return path


def record(tool, root, version):
    proc = subprocess.run([str(tool), str(root), version, str(EPISODES)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def expected_state(e, n):
    return np.array([[e * 100 + i + d / 10 for d in range(6)] for i in range(n)], dtype=np.float32)


def lengths():
    return [10 + 3 * e for e in range(EPISODES)]


def check_data_file(path, e, start):
    n = lengths()[e]
    table = pq.read_table(path)
    assert table.column_names == ["observation.state", "action", "timestamp", "frame_index", "episode_index", "index",
                                  "task_index"]
    assert table.schema.field("observation.state").type == pa.list_(pa.field("element", pa.float32()))
    state = np.array(table.column("observation.state").to_pylist(), dtype=np.float32)
    np.testing.assert_array_equal(state, expected_state(e, n))
    np.testing.assert_array_equal(np.array(table.column("action").to_pylist(), dtype=np.float32), -expected_state(e, n))
    np.testing.assert_array_equal(table.column("timestamp").to_numpy(), (np.arange(n) / FPS).astype(np.float32))
    np.testing.assert_array_equal(table.column("index").to_numpy(), np.arange(start, start + n))
    assert set(table.column("episode_index").to_pylist()) == {e}
    assert set(table.column("task_index").to_pylist()) == {e % 2}
    hf = json.loads(table.schema.metadata[b"huggingface"])["info"]["features"]
    assert hf["observation.state"] == {"feature": {"dtype": "float32", "_type": "Value"}, "length": 6, "_type": "Sequence"}
    assert hf["timestamp"] == {"dtype": "float32", "_type": "Value"}
    return state


def check_video(path, start, n, offset=0.0):
    with av.open(str(path)) as c:
        stream = c.streams.video[0]
        assert stream.codec_context.name in ("libdav1d", "av1", "libaom-av1")
        assert stream.codec_context.pix_fmt == "yuv420p"
        assert (stream.codec_context.width, stream.codec_context.height) == (96, 64)
        frames = [(f.time, f.to_ndarray(format="rgb24")) for f in c.decode(video=0)]
    assert len(frames) == n
    for i, (t, img) in enumerate(frames):
        assert abs(t - (offset + i / FPS)) < 1e-6
        assert round((img[4:12, 4:12, 1].mean() - 10) / 20) == (start + i) % 12


@pytest.mark.parametrize("version", ["v2.1", "v3.0"])
def test_recorded_dataset_follows_the_spec(tmp_path, write_tool, version):
    root = tmp_path / "ds"
    record(write_tool, root, version)
    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["codebase_version"] == version and info["fps"] == FPS
    assert info["total_episodes"] == EPISODES and info["total_frames"] == sum(lengths()) and info["total_tasks"] == 2
    assert list(info["features"])[:3] == ["observation.state", "action", "observation.images.top"]
    assert list(info["features"])[3:] == ["timestamp", "frame_index", "episode_index", "index", "task_index"]
    cam = info["features"]["observation.images.top"]
    assert cam["shape"] == [64, 96, 3] and cam["names"] == ["height", "width", "channels"]
    assert cam["info"]["video.codec"] == "av1" and cam["info"]["video.pix_fmt"] == "yuv420p"
    all_state = []
    start = 0
    for e, n in enumerate(lengths()):
        if version == "v2.1":
            data = root / f"data/chunk-000/episode_{e:06d}.parquet"
            video = root / f"videos/chunk-000/observation.images.top/episode_{e:06d}.mp4"
        else:
            data = root / f"data/chunk-000/file-{e:03d}.parquet"
            video = root / f"videos/observation.images.top/chunk-000/file-{e:03d}.mp4"
            assert pq.ParquetFile(data).metadata.num_row_groups == 1  # one row group per episode
        all_state.append(check_data_file(data, e, start))
        check_video(video, start, n)
        start += n
    all_state = np.concatenate(all_state)
    if version == "v2.1":
        assert [json.loads(line) for line in (root / "meta/tasks.jsonl").read_text().splitlines()] == [
            {"task_index": 0, "task": "pick the cube"}, {"task_index": 1, "task": "place the cube"}]
        episodes = [json.loads(line) for line in (root / "meta/episodes.jsonl").read_text().splitlines()]
        assert [(x["episode_index"], x["length"], x["tasks"]) for x in episodes] == [
            (e, n, ["pick the cube" if e % 2 == 0 else "place the cube"]) for e, n in enumerate(lengths())]
        stats = [json.loads(line) for line in (root / "meta/episodes_stats.jsonl").read_text().splitlines()]
        for e, s in enumerate(stats):
            x = expected_state(e, lengths()[e]).astype(np.float64)
            st = s["stats"]["observation.state"]
            np.testing.assert_allclose(st["mean"], x.mean(0), rtol=1e-12)
            np.testing.assert_allclose(st["std"], x.std(0), rtol=1e-9)
            assert st["count"] == [lengths()[e]]
            img = s["stats"]["observation.images.top"]
            assert np.array(img["mean"]).shape == (3, 1, 1)
    else:
        tasks = pq.read_table(root / "meta/tasks.parquet").to_pylist()
        assert tasks == [{"task": "pick the cube", "task_index": 0}, {"task": "place the cube", "task_index": 1}]
        eps = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
        for e, row in enumerate(eps):
            assert row["tasks"] == ["pick the cube" if e % 2 == 0 else "place the cube"]
            assert row["dataset_to_index"] - row["dataset_from_index"] == row["length"] == lengths()[e]
            assert row["videos/observation.images.top/from_timestamp"] == 0.0
            assert row["data/file_index"] == e
        stats = json.loads((root / "meta/stats.json").read_text())["observation.state"]
        x = all_state.astype(np.float64)
        np.testing.assert_allclose(stats["mean"], x.mean(0), rtol=1e-9)
        np.testing.assert_allclose(stats["std"], x.std(0), rtol=1e-9)  # pooled variance: exact
        np.testing.assert_allclose(stats["min"], x.min(0))
        assert stats["count"] == [sum(lengths())]
        assert "q01" in stats and "q99" in stats


def test_per_episode_quantiles_are_exact(tmp_path, write_tool):
    """v3 per-episode quantiles (before aggregation) equal numpy.quantile: checked through the
    single-episode dataset, whose stats.json is that episode's statistics."""
    root = tmp_path / "one"
    proc = subprocess.run([str(write_tool), str(root), "v3.0", "1"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    stats = json.loads((root / "meta/stats.json").read_text())["observation.state"]
    x = expected_state(0, 10).astype(np.float64)
    for name, q in [("q01", 0.01), ("q10", 0.10), ("q50", 0.50), ("q90", 0.90), ("q99", 0.99)]:
        np.testing.assert_allclose(stats[name], np.quantile(x, q, axis=0), rtol=1e-12)


@pytest.mark.parametrize("version", ["v2.1", "v3.0"])
def test_round_trip_through_our_reader(tmp_path, write_tool, run_fluxvla, version):
    root = tmp_path / "ds"
    record(write_tool, root, version)
    out = tmp_path / "out"
    run_fluxvla("dataset", "frames", root, "--episode", 2, "--frames", "0,7,15", "--save-dir", out)
    np.testing.assert_array_equal(np.load(out / "observation.state.npy"), expected_state(2, 16)[[0, 7, 15]])
    video = np.load(out / "observation.images.top.npy")
    for row, f in enumerate([0, 7, 15]):
        assert round((video[row, 4:12, 4:12, 1].mean() - 10) / 20) == (sum(lengths()[:2]) + f) % 12


def test_interrupted_save_leaves_previous_episodes_readable(tmp_path, write_tool, run_fluxvla):
    """An episode whose save stopped after its metadata lines but before info.json (the commit
    point) is ignored; the dataset loads with its committed episodes."""
    root = tmp_path / "ds"
    record(write_tool, root, "v2.1")
    with open(root / "meta/episodes.jsonl", "a") as f:
        f.write(json.dumps({"episode_index": EPISODES, "tasks": ["x"], "length": 4}) + "\n")
    got = json.loads(run_fluxvla("dataset", "info", root, "--json").stdout)
    assert len(got["episodes"]) == EPISODES and got["total_frames"] == sum(lengths())


@pytest.mark.parametrize("version", ["v2.1", "v3.0"])
def test_image_features_are_png_structs(tmp_path, write_tool, run_fluxvla, version):
    """Image features are stored as HF datasets does ({bytes: PNG, path}); PIL decodes them to the
    exact pixels, and our reader returns the same (PNG is lossless)."""
    Image = pytest.importorskip("PIL.Image")
    import io as stdio
    root = tmp_path / "ds"
    proc = subprocess.run([str(write_tool), str(root), version, "2", "av1", "image"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    info = json.loads((root / "meta/info.json").read_text())
    assert info["features"]["observation.images.side"]["dtype"] == "image"
    data = root / ("data/chunk-000/episode_000001.parquet" if version == "v2.1" else "data/chunk-000/file-001.parquet")
    table = pq.read_table(data)
    assert table.schema.field("observation.images.side").type == pa.struct([("bytes", pa.binary()), ("path", pa.string())])
    hf = json.loads(table.schema.metadata[b"huggingface"])["info"]["features"]
    assert hf["observation.images.side"] == {"_type": "Image"}
    start = lengths()[0]
    def expected(g):
        y, x = np.mgrid[0:32, 0:48]
        return np.stack([(x + g) % 256, (y * 2) % 256, np.full_like(x, g % 256)], axis=-1).astype(np.uint8)
    cells = table.column("observation.images.side").to_pylist()
    for i in [0, 6]:
        img = np.array(Image.open(stdio.BytesIO(cells[i]["bytes"])).convert("RGB"))
        np.testing.assert_array_equal(img, expected(start + i))
    out = tmp_path / "out"
    run_fluxvla("dataset", "frames", root, "--episode", 1, "--frames", "0,6", "--save-dir", out)
    ours = np.load(out / "observation.images.side.npy")
    np.testing.assert_array_equal(ours[1], expected(start + 6))
    assert json.loads(run_fluxvla("dataset", "validate", root, "--json").stdout)["ok"]
