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
pd = pytest.importorskip("pandas")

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


def check_data_file(path, e, start, row_offset=0):
    n = lengths()[e]
    table = pq.read_table(path).slice(row_offset, n)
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
        else:  # default limits (100 / 200 MB): every episode packed into file-000
            data = root / "data/chunk-000/file-000.parquet"
            video = root / "videos/observation.images.top/chunk-000/file-000.mp4"
            assert pq.ParquetFile(data).metadata.num_row_groups == EPISODES  # one row group per episode
        all_state.append(check_data_file(data, e, start, 0 if version == "v2.1" else start))
        if version == "v2.1":
            check_video(video, start, n)
        start += n
    if version == "v3.0":
        check_video(root / "videos/observation.images.top/chunk-000/file-000.mp4", 0, sum(lengths()))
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
        # As LeRobot reads it: pandas, the task strings in the index (a sample's task is
        # tasks.iloc[task_index].name), task_index the one column.
        tasks = pd.read_parquet(root / "meta/tasks.parquet")
        assert list(tasks.columns) == ["task_index"]
        assert list(tasks.index) == ["pick the cube", "place the cube"]
        assert [tasks.iloc[i].name for i in (0, 1)] == ["pick the cube", "place the cube"]
        assert list(tasks["task_index"]) == [0, 1]
        eps = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
        for e, row in enumerate(eps):
            assert row["tasks"] == ["pick the cube" if e % 2 == 0 else "place the cube"]
            assert row["dataset_to_index"] - row["dataset_from_index"] == row["length"] == lengths()[e]
            assert row["videos/observation.images.top/from_timestamp"] == sum(lengths()[:e]) / FPS
            assert row["data/file_index"] == 0 and row["dataset_from_index"] == sum(lengths()[:e])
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
    data = root / ("data/chunk-000/episode_000001.parquet" if version == "v2.1" else "data/chunk-000/file-000.parquet")
    table = pq.read_table(data)
    if version == "v3.0":
        table = table.slice(lengths()[0])  # episode 1 follows episode 0 in the packed file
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


# --- v3.0 file packing -------------------------------------------------------------------------

PACK_EPISODES = 5
PACK_ARGS = ["--data-mb=0.01", "--video-mb=0.008"]  # a few KB: 5 episodes land in 2-3 files
CAM = "observation.images.top"


def record_packed(tool, root, *extra, episodes=PACK_EPISODES, check=True):
    proc = subprocess.run([str(tool), str(root), "v3.0", str(episodes), *PACK_ARGS, *extra],
                          capture_output=True, text=True)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def pack_lengths(episodes=PACK_EPISODES):
    return [10 + 3 * e for e in range(episodes)]


def episode_rows(root):
    return pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pylist()


def expected_matrix(g):
    return np.array([[g + r * 10 + c / 10 for c in range(3)] for r in range(2)], dtype=np.float32)


def check_packed_dataset(root, run_fluxvla, episodes):
    """Layout, episode rows, data rows, packed videos and our reader, for `episodes` committed
    episodes of the deterministic tool dataset."""
    lens = pack_lengths(episodes)
    info = json.loads((root / "meta/info.json").read_text())
    assert info["total_episodes"] == episodes and info["total_frames"] == sum(lens)
    rows = episode_rows(root)[:episodes]  # rows beyond total_episodes are uncommitted
    starts = np.cumsum([0] + lens)
    by_data, by_video = {}, {}
    for e, row in enumerate(rows):
        assert row["episode_index"] == e and row["length"] == lens[e]
        assert (row["dataset_from_index"], row["dataset_to_index"]) == (starts[e], starts[e + 1])
        by_data.setdefault((row["data/chunk_index"], row["data/file_index"]), []).append(e)
        by_video.setdefault((row[f"videos/{CAM}/chunk_index"], row[f"videos/{CAM}/file_index"]), []).append(e)
    for groups in (by_data, by_video):  # consecutive episodes per file, files in order
        flat = [e for key in sorted(groups) for e in groups[key]]
        assert flat == list(range(episodes))
    for (chunk, file), eps in by_data.items():
        pf = pq.ParquetFile(root / f"data/chunk-{chunk:03d}/file-{file:03d}.parquet")
        assert pf.metadata.num_row_groups >= len(eps)  # one row group per episode (+ uncommitted tail)
        table = pf.read()
        index = table.column("index").to_numpy()
        first = starts[eps[0]]
        for e in eps:
            lo, hi = starts[e] - first, starts[e + 1] - first
            np.testing.assert_array_equal(index[lo:hi], np.arange(starts[e], starts[e + 1]))
            state = np.array(table.column("observation.state").to_pylist()[lo:hi], dtype=np.float32)
            np.testing.assert_array_equal(state, expected_state(e, lens[e]))
            assert set(table.column("episode_index").to_pylist()[lo:hi]) == {e}
    for (chunk, file), eps in by_video.items():
        path = root / f"videos/{CAM}/chunk-{chunk:03d}/file-{file:03d}.mp4"
        with av.open(str(path)) as c:
            frames = [(f.time, f.to_ndarray(format="rgb24")) for f in c.decode(video=0)]
        offset = 0
        for e in eps:
            row = rows[e]
            # from_timestamp is the exact start of the episode in the file: frames before it / fps.
            assert row[f"videos/{CAM}/from_timestamp"] == pytest.approx(offset / FPS, abs=1e-12)
            assert row[f"videos/{CAM}/to_timestamp"] == pytest.approx((offset + lens[e]) / FPS, abs=1e-12)
            t0 = row[f"videos/{CAM}/from_timestamp"]
            for i in range(lens[e]):
                t, img = frames[offset + i]
                assert abs(t - (t0 + i / FPS)) < 1e-4  # the reader's tolerance_s
                assert round((img[4:12, 4:12, 1].mean() - 10) / 20) == (starts[e] + i) % 12
            offset += lens[e]
        assert len(frames) >= offset  # committed frames (+ an uncommitted tail after a crash)
    report = json.loads(run_fluxvla("dataset", "validate", root, "--json").stdout)
    assert report["ok"], report["problems"]
    assert report["episodes_checked"] == episodes and report["frames_checked"] == sum(lens)
    return by_data, by_video


def test_v30_packs_episodes_up_to_the_size_limits(tmp_path, write_tool, run_fluxvla):
    root = tmp_path / "ds"
    record_packed(write_tool, root, "--matrix")
    info = json.loads((root / "meta/info.json").read_text())
    assert info["data_files_size_in_mb"] == 0.01 and info["video_files_size_in_mb"] == 0.008
    by_data, by_video = check_packed_dataset(root, run_fluxvla, PACK_EPISODES)
    assert 2 <= len(by_data) <= 3 and max(len(v) for v in by_data.values()) >= 2, by_data
    assert 2 <= len(by_video) <= 4 and max(len(v) for v in by_video.values()) >= 2, by_video
    for (chunk, file), eps in by_data.items():
        size = (root / f"data/chunk-{chunk:03d}/file-{file:03d}.parquet").stat().st_size
        assert len(eps) == 1 or size < 0.01 * 1024 * 1024 * 1.05, (file, size)
    assert not (root / ".staging").exists()
    # Every frame through our reader equals what was written.
    lens = pack_lengths()
    starts = np.cumsum([0] + lens)
    for e, n in enumerate(lens):
        out = tmp_path / f"out{e}"
        run_fluxvla("dataset", "frames", root, "--episode", e, "--frames", ",".join(map(str, range(n))),
                    "--save-dir", out)
        np.testing.assert_array_equal(np.load(out / "observation.state.npy"), expected_state(e, n))
        np.testing.assert_array_equal(np.load(out / "action.npy"), -expected_state(e, n))
        matrix = np.load(out / "observation.matrix.npy")
        assert matrix.shape == (n, 2, 3)
        np.testing.assert_array_equal(matrix, np.stack([expected_matrix(starts[e] + i) for i in range(n)]))
        video = np.load(out / f"{CAM}.npy")
        for i in range(n):
            assert round((video[i, 4:12, 4:12, 1].mean() - 10) / 20) == (starts[e] + i) % 12
    # 2-D feature: nested lists for pyarrow, HF datasets' Array2D in the `huggingface` metadata.
    table = pq.read_table(root / "data/chunk-000/file-000.parquet")
    assert table.schema.field("observation.matrix").type == pa.list_(pa.field("element", pa.list_(
        pa.field("element", pa.float32()))))
    np.testing.assert_array_equal(np.array(table.column("observation.matrix").to_pylist()[0], dtype=np.float32),
                                  expected_matrix(0))
    hf = json.loads(table.schema.metadata[b"huggingface"])["info"]["features"]
    assert hf["observation.matrix"] == {"shape": [2, 3], "dtype": "float32", "_type": "Array2D"}
    assert info["features"]["observation.matrix"]["shape"] == [2, 3]
    # Per-episode statistics columns (LeRobot's stats/<feature>/<stat>).
    pt = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet")
    assert pt.schema.field("stats/observation.state/mean").type == pa.list_(pa.field("element", pa.float64()))
    assert pt.schema.field("stats/observation.state/count").type == pa.list_(pa.field("element", pa.int64()))
    for e, row in enumerate(pt.to_pylist()):
        x = expected_state(e, lens[e]).astype(np.float64)
        np.testing.assert_allclose(row["stats/observation.state/mean"], x.mean(0), rtol=1e-12)
        np.testing.assert_allclose(row["stats/observation.state/std"], x.std(0), rtol=1e-9)
        np.testing.assert_allclose(row["stats/observation.state/q50"], np.quantile(x, 0.5, axis=0), rtol=1e-12)
        assert row["stats/observation.state/count"] == [lens[e]]
        m = np.stack([expected_matrix(starts[e] + i) for i in range(lens[e])]).astype(np.float64)
        np.testing.assert_allclose(np.array(row["stats/observation.matrix/mean"]), m.mean(0), rtol=1e-6)
        assert np.array(row[f"stats/{CAM}/mean"]).shape == (3, 1, 1)
    stats = json.loads((root / "meta/stats.json").read_text())
    assert np.array(stats["observation.matrix"]["mean"]).shape == (2, 3)


def test_v30_file_indices_roll_over_to_the_next_chunk(tmp_path, write_tool, run_fluxvla):
    """A limit smaller than any episode gives one file per episode; chunks_size = 2 files per chunk."""
    root = tmp_path / "ds"
    proc = subprocess.run([str(write_tool), str(root), "v3.0", "5", "--data-mb=0.0001", "--video-mb=0.0001",
                           "--chunks-size=2"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    rows = episode_rows(root)
    assert [(r["data/chunk_index"], r["data/file_index"]) for r in rows] == [(0, 0), (0, 1), (1, 0), (1, 1), (2, 0)]
    assert [(r[f"videos/{CAM}/chunk_index"], r[f"videos/{CAM}/file_index"]) for r in rows] == [
        (0, 0), (0, 1), (1, 0), (1, 1), (2, 0)]
    assert all(r[f"videos/{CAM}/from_timestamp"] == 0.0 for r in rows)
    assert (root / "data/chunk-002/file-000.parquet").exists()
    assert json.loads(run_fluxvla("dataset", "validate", root, "--json").stdout)["ok"]


CRASH_STEPS = ["data_staged", "data_published", f"video_published:{CAM}", "metadata_written", "committed"]


@pytest.mark.parametrize("crash_episode", [2, 3])
@pytest.mark.parametrize("step", CRASH_STEPS)
def test_sigkill_during_save_keeps_the_saved_episodes(tmp_path, write_tool, run_fluxvla, step, crash_episode):
    """The tool SIGKILLs itself at each step of save_episode() (appending to the current files or
    starting new ones); the dataset validates with every episode saved before (and the crashed one
    when the kill came after info.json)."""
    root = tmp_path / "ds"
    proc = record_packed(write_tool, root, f"--crash-at={step}@{crash_episode}", check=False)
    assert proc.returncode == -9, proc.stderr
    committed = crash_episode + 1 if step == "committed" else crash_episode
    check_packed_dataset(root, run_fluxvla, committed)
    for f in (root / "data").rglob("*.parquet"):
        pq.read_table(f)  # every data file stays a complete Parquet file


@pytest.mark.parametrize("step", CRASH_STEPS[:-1])
def test_failed_save_rolls_back_and_the_retry_matches_a_clean_run(tmp_path, write_tool, run_fluxvla, step):
    clean, retried = tmp_path / "clean", tmp_path / "retried"
    record_packed(write_tool, clean)
    proc = record_packed(write_tool, retried, f"--fail-at={step}@3")
    assert "retrying" in proc.stderr
    assert not (retried / ".staging").exists()
    check_packed_dataset(retried, run_fluxvla, PACK_EPISODES)
    def files(root):
        return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())
    assert files(clean) == files(retried)
    for f in files(clean):
        if f.endswith(".parquet"):
            assert pq.read_table(clean / f).equals(pq.read_table(retried / f)), f
    assert episode_rows(clean) == episode_rows(retried)


def test_convert_packed_v30_to_v21_is_refused_naming_the_file(tmp_path, write_tool, run_fluxvla):
    root = tmp_path / "ds"
    record_packed(write_tool, root)
    proc = run_fluxvla("dataset", "convert", root, tmp_path / "out", "--to", "v2.1", check=False)
    assert proc.returncode != 0
    assert "data/chunk-000/file-000.parquet" in proc.stderr and "not implemented" in proc.stderr


def test_convert_unpacked_v30_to_v21_carries_episode_stats(tmp_path, write_tool, run_fluxvla):
    """One episode per file (tiny limits): the conversion works and takes the per-episode statistics,
    camera statistics included, from the episode table's stats/ columns."""
    root = tmp_path / "ds"
    proc = subprocess.run([str(write_tool), str(root), "v3.0", "3", "--data-mb=0.0001", "--video-mb=0.0001"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "v21"
    run_fluxvla("dataset", "convert", root, out, "--to", "v2.1")
    stats = [json.loads(line) for line in (out / "meta/episodes_stats.jsonl").read_text().splitlines()]
    rows = episode_rows(root)
    for row, s in zip(rows, stats):
        np.testing.assert_allclose(s["stats"][CAM]["mean"], row[f"stats/{CAM}/mean"], rtol=1e-12)
        np.testing.assert_allclose(s["stats"]["observation.state"]["mean"], row["stats/observation.state/mean"])
        assert "q01" not in s["stats"]["observation.state"]
    assert json.loads(run_fluxvla("dataset", "validate", out, "--json").stdout)["ok"]
