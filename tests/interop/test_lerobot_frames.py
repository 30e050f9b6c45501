"""Frame access: `fluxvla dataset frames` on LeRobot v2.1 and v3.0 datasets built in Python
(pyarrow data files, PyAV-encoded AV1 videos as LeRobot encodes them: libsvtav1, yuv420p, g=2,
crf=30). Numeric columns must equal pyarrow's values exactly; video frames must equal PyAV's
decode of the same file at the same timestamp within 1 level (same bitstream, both swscale
bilinear BT.601; see test_video.py), and must be the right frame (a marker block per frame)."""
import json

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")
av = pytest.importorskip("av")

FPS = 30
LENGTHS = [9, 14, 6]
H, W = 64, 96


def image(k):
    y, x = np.mgrid[0:H, 0:W]
    img = np.stack([x * 255 / W, y * 255 / H, 128 + 60 * np.sin((x + y) / 9)], axis=-1)
    img[0:16, 0:16] = 10 + 20 * (k % 12)  # frame marker
    return img.astype(np.uint8)


def marker(frame):
    return int(round((frame[4:12, 4:12, 1].mean() - 10) / 20))


def encode(path, frames):
    path.parent.mkdir(parents=True, exist_ok=True)
    with av.open(str(path), "w") as out:
        stream = out.add_stream("libsvtav1", rate=FPS, options={"g": "2", "crf": "30"})
        stream.pix_fmt = "yuv420p"
        stream.height, stream.width = H, W
        for img in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)


def pyav_frame_at(path, t):
    with av.open(str(path)) as container:
        best = None
        for frame in container.decode(video=0):
            if best is None or abs(frame.time - t) < abs(best[0] - t):
                best = (frame.time, frame.to_ndarray(format="rgb24"))
        return best


def features():
    return {"observation.images.top": {"dtype": "video", "shape": [H, W, 3], "names": ["height", "width", "channels"],
                                       "info": {"video.fps": FPS, "video.codec": "av1", "video.pix_fmt": "yuv420p"}},
            "observation.state": {"dtype": "float32", "shape": [4], "names": None},
            "timestamp": {"dtype": "float32", "shape": [1], "names": None},
            "frame_index": {"dtype": "int64", "shape": [1], "names": None},
            "episode_index": {"dtype": "int64", "shape": [1], "names": None},
            "index": {"dtype": "int64", "shape": [1], "names": None},
            "task_index": {"dtype": "int64", "shape": [1], "names": None}}


def episode_table(e, n, start):
    state = (np.arange(n * 4, dtype=np.float32).reshape(n, 4) + 100 * e)
    return pa.table({
        "observation.state": pa.FixedSizeListArray.from_arrays(pa.array(state.ravel()), 4),
        "timestamp": pa.array((np.arange(n) / FPS).astype(np.float32)),
        "frame_index": pa.array(np.arange(n, dtype=np.int64)),
        "episode_index": pa.array(np.full(n, e, dtype=np.int64)),
        "index": pa.array(np.arange(start, start + n, dtype=np.int64)),
        "task_index": pa.array(np.full(n, e % 2, dtype=np.int64)),
    })


def stats_line(e, n):
    return {"episode_index": e, "stats": {"observation.state": {"min": [0] * 4, "max": [1] * 4, "mean": [0] * 4,
                                                                 "std": [1] * 4, "count": [n]}}}


def build_v21(root):
    (root / "meta").mkdir(parents=True)
    info = {"codebase_version": "v2.1", "robot_type": "sim", "total_episodes": len(LENGTHS), "total_frames": sum(LENGTHS),
            "total_tasks": 2, "total_videos": len(LENGTHS), "total_chunks": 1, "chunks_size": 1000, "fps": FPS,
            "splits": {}, "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
            "video_path": "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4",
            "features": features()}
    (root / "meta" / "info.json").write_text(json.dumps(info))
    (root / "meta" / "tasks.jsonl").write_text('{"task_index": 0, "task": "pick"}\n{"task_index": 1, "task": "place"}\n')
    (root / "meta" / "episodes.jsonl").write_text("".join(
        json.dumps({"episode_index": e, "tasks": ["pick" if e % 2 == 0 else "place"], "length": n}) + "\n"
        for e, n in enumerate(LENGTHS)))
    (root / "meta" / "episodes_stats.jsonl").write_text("".join(json.dumps(stats_line(e, n)) + "\n" for e, n in enumerate(LENGTHS)))
    start = 0
    for e, n in enumerate(LENGTHS):
        path = root / f"data/chunk-000/episode_{e:06d}.parquet"
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(episode_table(e, n, start), path)
        encode(root / f"videos/chunk-000/observation.images.top/episode_{e:06d}.mp4", [image(start + i) for i in range(n)])
        start += n


def build_v30(root):
    (root / "meta" / "episodes" / "chunk-000").mkdir(parents=True)
    info = {"codebase_version": "v3.0", "robot_type": "sim", "total_episodes": len(LENGTHS), "total_frames": sum(LENGTHS),
            "total_tasks": 2, "chunks_size": 1000, "data_files_size_in_mb": 100, "video_files_size_in_mb": 200,
            "fps": FPS, "splits": {}, "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
            "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4", "features": features()}
    (root / "meta" / "info.json").write_text(json.dumps(info))
    pq.write_table(pa.table({"task": ["pick", "place"], "task_index": pa.array([0, 1], type=pa.int64())}),
                   root / "meta" / "tasks.parquet")
    # One data file with a row group per episode; one concatenated video.
    tables, rows, start = [], [], 0
    for e, n in enumerate(LENGTHS):
        tables.append(episode_table(e, n, start))
        rows.append({"episode_index": e, "tasks": ["pick" if e % 2 == 0 else "place"], "length": n,
                     "data/chunk_index": 0, "data/file_index": 0, "dataset_from_index": start,
                     "dataset_to_index": start + n, "videos/observation.images.top/chunk_index": 0,
                     "videos/observation.images.top/file_index": 0,
                     "videos/observation.images.top/from_timestamp": start / FPS,
                     "videos/observation.images.top/to_timestamp": (start + n) / FPS})
        start += n
    path = root / "data/chunk-000/file-000.parquet"
    path.parent.mkdir(parents=True)
    with pq.ParquetWriter(path, tables[0].schema) as writer:
        for t in tables:
            writer.write_table(t)
    pq.write_table(pa.Table.from_pylist(rows), root / "meta/episodes/chunk-000/file-000.parquet")
    (root / "meta" / "stats.json").write_text(json.dumps({"observation.state": stats_line(0, 1)["stats"]["observation.state"]}))
    encode(root / "videos/observation.images.top/chunk-000/file-000.mp4", [image(i) for i in range(sum(LENGTHS))])


@pytest.mark.parametrize("build", [build_v21, build_v30], ids=["v2.1", "v3.0"])
def test_frames_match_pyarrow_and_pyav(tmp_path, run_fluxvla, build):
    build(tmp_path)
    out = tmp_path / "out"
    episode, frames = 1, [0, 5, 13]
    run_fluxvla("dataset", "frames", tmp_path, "--episode", episode, "--frames", ",".join(map(str, frames)),
                "--save-dir", out)
    state = np.load(out / "observation.state.npy")
    table = episode_table(episode, LENGTHS[episode], sum(LENGTHS[:episode]))
    expected = np.array(table.column("observation.state").to_pylist(), dtype=np.float32)[frames]
    np.testing.assert_array_equal(state, expected)
    np.testing.assert_array_equal(np.load(out / "index.npy"), np.array(frames) + sum(LENGTHS[:episode]))
    video = np.load(out / "observation.images.top.npy")
    assert video.shape == (3, H, W, 3) and video.dtype == np.uint8
    start = sum(LENGTHS[:episode])
    if build is build_v21:
        path, offset = tmp_path / f"videos/chunk-000/observation.images.top/episode_{episode:06d}.mp4", 0.0
    else:
        path, offset = tmp_path / "videos/observation.images.top/chunk-000/file-000.mp4", start / FPS
    for row, f in enumerate(frames):
        assert marker(video[row]) == (start + f) % 12, f"frame {f} is the wrong frame"
        t, reference = pyav_frame_at(path, offset + f / FPS)
        assert abs(t - (offset + f / FPS)) < 1e-4
        assert np.abs(video[row].astype(int) - reference.astype(int)).max() <= 1


def test_global_index_and_task(tmp_path, run_fluxvla):
    build_v21(tmp_path)
    out = tmp_path / "out"
    proc = run_fluxvla("dataset", "frames", tmp_path, "--index", LENGTHS[0] + 2, "--keys", "observation.state,task",
                       "--save-dir", out)
    assert 'task: "place"' in proc.stdout
    np.testing.assert_array_equal(np.load(out / "observation.state.npy"), np.arange(8, 12, dtype=np.float32) + 100)


def test_timestamp_gap_is_reported_with_episode_and_frame(tmp_path, run_fluxvla):
    build_v21(tmp_path)
    path = tmp_path / "data/chunk-000/episode_000002.parquet"
    table = pq.read_table(path)
    ts = np.arange(LENGTHS[2], dtype=np.float32) / FPS
    ts[4:] += 0.5
    pq.write_table(table.set_column(table.schema.get_field_index("timestamp"), "timestamp", pa.array(ts)), path)
    proc = run_fluxvla("dataset", "frames", tmp_path, "--episode", 2, "--frames", "0", check=False)
    assert proc.returncode == 1
    assert "episode 2" in proc.stderr and "frames 3 and 4" in proc.stderr


def test_missing_video_and_bad_keys(tmp_path, run_fluxvla):
    build_v21(tmp_path)
    (tmp_path / "videos/chunk-000/observation.images.top/episode_000001.mp4").unlink()
    proc = run_fluxvla("dataset", "frames", tmp_path, "--episode", 1, "--frames", "0", check=False)
    assert proc.returncode == 1 and "episode_000001.mp4" in proc.stderr and "camera 'observation.images.top'" in proc.stderr
    proc = run_fluxvla("dataset", "frames", tmp_path, "--index", 0, "--keys", "observation.sate", check=False)
    assert proc.returncode == 1 and "did you mean 'observation.state'?" in proc.stderr
