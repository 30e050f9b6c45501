"""LeRobot dataset metadata read by `fluxvla dataset info --json`, against datasets built here in
Python exactly as LeRobot lays them out (formats/lerobot.md): v2.1 (jsonl metadata, one parquet
per episode) and v3.0 (parquet episode tables across files, tasks.parquet, stats.json).
Aggregated v2.1 statistics are checked against numpy over the concatenated frames."""
import json

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

FPS = 30
LENGTHS = [12, 7, 20, 5, 9]
TASKS = ["pick the cube", "open the drawer", "pick the cube again"]


def frames(seed, n):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 6)).astype(np.float32), rng.normal(size=(n, 6)).astype(np.float32)


def features(video=True):
    f = {
        "observation.state": {"dtype": "float32", "shape": [6], "names": {"motors": [f"j{i}" for i in range(6)]}},
        "action": {"dtype": "float32", "shape": [6], "names": [f"j{i}" for i in range(6)]},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
        "frame_index": {"dtype": "int64", "shape": [1], "names": None},
        "episode_index": {"dtype": "int64", "shape": [1], "names": None},
        "index": {"dtype": "int64", "shape": [1], "names": None},
        "task_index": {"dtype": "int64", "shape": [1], "names": None},
    }
    if video:
        f = {"observation.images.top": {"dtype": "video", "shape": [64, 96, 3], "names": ["height", "width", "channels"],
                                        "info": {"video.height": 64, "video.width": 96, "video.codec": "av1",
                                                 "video.pix_fmt": "yuv420p", "video.is_depth_map": False,
                                                 "video.fps": FPS, "video.channels": 3, "has_audio": False}},
             "observation.images.wrist": {"dtype": "video", "shape": [3, 48, 64], "names": ["channels", "height", "width"],
                                          "info": {"video.fps": FPS}},
             **f}
    return f


def episode_stats(state, action):
    def s(x):
        return {"min": x.min(0).tolist(), "max": x.max(0).tolist(), "mean": x.mean(0).tolist(),
                "std": x.std(0).tolist(), "count": [len(x)]}
    return {"observation.state": s(state), "action": s(action)}


def build_v21(root):
    (root / "meta").mkdir(parents=True)
    info = {"codebase_version": "v2.1", "robot_type": "aloha", "total_episodes": len(LENGTHS),
            "total_frames": sum(LENGTHS), "total_tasks": len(TASKS), "total_videos": 2 * len(LENGTHS), "total_chunks": 1,
            "chunks_size": 1000, "fps": FPS, "splits": {"train": f"0:{len(LENGTHS)}"},
            "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
            "video_path": "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4",
            "features": features(), "some_future_key": {"ignored": True}}
    (root / "meta" / "info.json").write_text(json.dumps(info, indent=4))
    (root / "meta" / "tasks.jsonl").write_text("".join(json.dumps({"task_index": i, "task": t}) + "\n" for i, t in enumerate(TASKS)))
    episodes, stats, all_state = [], [], []
    index = 0
    for e, n in enumerate(LENGTHS):
        state, action = frames(e, n)
        all_state.append(state)
        episodes.append({"episode_index": e, "tasks": [TASKS[e % 3]], "length": n})
        stats.append({"episode_index": e, "stats": episode_stats(state, action)})
        path = root / "data" / "chunk-000" / f"episode_{e:06d}.parquet"
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.table({
            "observation.state": pa.FixedSizeListArray.from_arrays(pa.array(state.ravel()), 6),
            "action": pa.FixedSizeListArray.from_arrays(pa.array(action.ravel()), 6),
            "timestamp": pa.array((np.arange(n) / FPS).astype(np.float32)),
            "frame_index": pa.array(np.arange(n, dtype=np.int64)),
            "episode_index": pa.array(np.full(n, e, dtype=np.int64)),
            "index": pa.array(np.arange(index, index + n, dtype=np.int64)),
            "task_index": pa.array(np.full(n, e % 3, dtype=np.int64)),
        }), path)
        index += n
    (root / "meta" / "episodes.jsonl").write_text("".join(json.dumps(x) + "\n" for x in episodes))
    (root / "meta" / "episodes_stats.jsonl").write_text("".join(json.dumps(x) + "\n" for x in stats))
    return np.concatenate(all_state)


def build_v30(root, task_column="task"):
    (root / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
    info = {"codebase_version": "v3.0", "robot_type": None, "total_episodes": len(LENGTHS), "total_frames": sum(LENGTHS),
            "total_tasks": len(TASKS), "chunks_size": 1000, "data_files_size_in_mb": 100, "video_files_size_in_mb": 200,
            "fps": FPS, "splits": {"train": f"0:{len(LENGTHS)}"},
            "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
            "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
            "features": features()}
    (root / "meta" / "info.json").write_text(json.dumps(info))
    pq.write_table(pa.table({task_column: TASKS, "task_index": pa.array(range(len(TASKS)), type=pa.int64())}),
                   root / "meta" / "tasks.parquet")
    rows = []
    start = 0
    # Episodes 0-2 in data file 0, 3-4 in data file 1; videos roll over per camera differently.
    for e, n in enumerate(LENGTHS):
        data_file = 0 if e < 3 else 1
        top_file, wrist_file = (0 if e < 2 else 1), (0 if e < 4 else 1)
        top_offset = sum(LENGTHS[:e]) - (0 if e < 2 else sum(LENGTHS[:2]))
        wrist_offset = sum(LENGTHS[:e]) - (0 if e < 4 else sum(LENGTHS[:4]))
        rows.append({"episode_index": e, "tasks": [TASKS[e % 3]], "length": n,
                     "data/chunk_index": 0, "data/file_index": data_file,
                     "dataset_from_index": start, "dataset_to_index": start + n,
                     "videos/observation.images.top/chunk_index": 0, "videos/observation.images.top/file_index": top_file,
                     "videos/observation.images.top/from_timestamp": top_offset / FPS,
                     "videos/observation.images.top/to_timestamp": (top_offset + n) / FPS,
                     "videos/observation.images.wrist/chunk_index": 0, "videos/observation.images.wrist/file_index": wrist_file,
                     "videos/observation.images.wrist/from_timestamp": wrist_offset / FPS,
                     "videos/observation.images.wrist/to_timestamp": (wrist_offset + n) / FPS,
                     "meta/episodes/chunk_index": 0, "meta/episodes/file_index": 0 if e < 3 else 1})
        start += n
    for file_index, part in [(0, rows[:3]), (1, rows[3:])]:
        table = pa.Table.from_pylist(part)
        pq.write_table(table, root / "meta" / "episodes" / "chunk-000" / f"file-{file_index:03d}.parquet")
    stats = {"observation.state": {"min": [0.0] * 6, "max": [1.0] * 6, "mean": [0.5] * 6, "std": [0.1] * 6,
                                   "count": [sum(LENGTHS)], "q01": [0.01] * 6, "q99": [0.99] * 6}}
    (root / "meta" / "stats.json").write_text(json.dumps(stats))
    return rows


def info(run_fluxvla, root):
    return json.loads(run_fluxvla("dataset", "info", root, "--json").stdout)


def test_v21_metadata_and_aggregated_stats(tmp_path, run_fluxvla):
    all_state = build_v21(tmp_path)
    got = info(run_fluxvla, tmp_path)
    assert got["codebase_version"] == "v2.1" and got["robot_type"] == "aloha" and got["fps"] == FPS
    assert got["tasks"] == TASKS
    keys = [f["key"] for f in got["features"]]
    assert keys[:3] == ["observation.images.top", "observation.images.wrist", "observation.state"]
    top, wrist = got["features"][0], got["features"][1]
    assert (top["layout"], top["height"], top["width"]) == ("HWC", 64, 96)
    assert (wrist["layout"], wrist["height"], wrist["width"]) == ("CHW", 48, 64)
    assert got["features"][2]["names"] == [f"j{i}" for i in range(6)]
    start = 0
    for e, (ep, n) in enumerate(zip(got["episodes"], LENGTHS)):
        assert (ep["episode_index"], ep["length"], ep["from_index"], ep["to_index"]) == (e, n, start, start + n)
        assert ep["data_file"] == f"data/chunk-000/episode_{e:06d}.parquet"
        assert ep["videos"]["observation.images.wrist"]["file"] == f"videos/chunk-000/observation.images.wrist/episode_{e:06d}.mp4"
        assert ep["videos"]["observation.images.top"]["from_timestamp"] == 0
        assert ep["tasks"] == [TASKS[e % 3]]
        start += n
    s = got["stats"]["observation.state"]
    np.testing.assert_allclose(s["mean"], all_state.mean(0), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(s["std"], all_state.std(0), rtol=1e-4, atol=1e-6)  # pooled variance is exact
    np.testing.assert_allclose(s["min"], all_state.min(0), rtol=1e-6)
    np.testing.assert_allclose(s["max"], all_state.max(0), rtol=1e-6)
    assert s["count"] == [sum(LENGTHS)]


@pytest.mark.parametrize("task_column", ["task", "__index_level_0__"])
def test_v30_metadata(tmp_path, run_fluxvla, task_column):
    rows = build_v30(tmp_path, task_column)
    got = info(run_fluxvla, tmp_path)
    assert got["codebase_version"] == "v3.0" and got["robot_type"] is None
    assert got["tasks"] == TASKS
    offsets = {0: 0, 1: 0}
    for ep, row in zip(got["episodes"], rows):
        assert ep["from_index"] == row["dataset_from_index"] and ep["to_index"] == row["dataset_to_index"]
        assert ep["data_file"] == f"data/chunk-000/file-{row['data/file_index']:03d}.parquet"
        expected_offset = row["dataset_from_index"] - (0 if row["data/file_index"] == 0 else sum(LENGTHS[:3]))
        assert ep["data_row_offset"] == expected_offset
        top = ep["videos"]["observation.images.top"]
        assert top["file"] == f"videos/observation.images.top/chunk-000/file-{row['videos/observation.images.top/file_index']:03d}.mp4"
        assert top["from_timestamp"] == row["videos/observation.images.top/from_timestamp"]
        assert ep["videos"]["observation.images.wrist"]["to_timestamp"] == row["videos/observation.images.wrist/to_timestamp"]
    assert got["stats"]["observation.state"]["q99"] == [0.99] * 6


@pytest.mark.parametrize("damage,needles", [
    (lambda r: (r / "meta" / "info.json").unlink(), ["meta/info.json", "cannot open"]),
    (lambda r: edit_info(r, total_frames=999), ["total_frames is 999", "episodes hold 53"]),
    (lambda r: edit_info(r, codebase_version="v9.9"), ["codebase_version", "unsupported version 'v9.9'"]),
    (lambda r: edit_info(r, fps="thirty"), ["fps", "positive number"]),
    (lambda r: edit_feature(r, "action", dtype="complex64"), ["features.action.dtype", "unknown dtype 'complex64'"]),
    (lambda r: edit_feature(r, "action", shape="6"), ["features.action.shape", "list of ints"]),
    (lambda r: edit_info(r, data_path="data/{chunk}/x.parquet"), ["data_path", "unknown placeholder '{chunk}'"]),
    (lambda r: (r / "meta" / "episodes.jsonl").write_text('{"episode_index": 0, "length": 12}\n{"episode_index": 1, "len'),
     ["episodes.jsonl:2", "invalid JSON"]),
    (lambda r: (r / "meta" / "episodes.jsonl").write_text('{"episode_index": 0}\n'), ["episodes.jsonl:1", "'length'"]),
])
def test_bad_metadata_is_named(tmp_path, run_fluxvla, damage, needles):
    build_v21(tmp_path)
    damage(tmp_path)
    proc = run_fluxvla("dataset", "info", tmp_path, check=False)
    assert proc.returncode == 1, proc.stdout
    for needle in needles:
        assert needle in proc.stderr, proc.stderr


def edit_info(root, **changes):
    path = root / "meta" / "info.json"
    info = json.loads(path.read_text())
    info.update(changes)
    path.write_text(json.dumps(info))


def edit_feature(root, key, **changes):
    path = root / "meta" / "info.json"
    info = json.loads(path.read_text())
    info["features"][key].update(changes)
    path.write_text(json.dumps(info))
