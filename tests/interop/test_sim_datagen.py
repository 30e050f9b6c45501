"""Simulated demonstrations read back by independent readers: `fluxvla datagen sim` writes a LeRobot
dataset that pyarrow (Parquet) and PyAV (AV1 / H.264 videos) read, with the frame counts, columns,
success flags and metadata the engine reports; `fluxvla sim view` / `record` outputs open in
Pillow / PyAV. The datasets are small (two lift_cube episodes at 64x64) to keep this fast."""
import json
import pathlib

import pytest

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")
av = pytest.importorskip("av")
Image = pytest.importorskip("PIL.Image")
np = pytest.importorskip("numpy")

from conftest import SOURCE_DIR  # noqa: E402


def write_config(tmp_path, out, fmt, codec):
    task = SOURCE_DIR / "configs" / "sim" / "tasks" / "lift_cube.yaml"
    cfg = tmp_path / f"datagen_{fmt}.yaml"
    cfg.write_text(
        "datagen:\n"
        f"  tasks: [{task}]\n"
        "  episodes: 2\n"
        "  workers: 2\n"
        f"  out: {out}\n"
        f"  format: v{fmt}\n"
        "  image_width: 64\n"
        "  image_height: 64\n"
        f"  codec: {codec}\n"
        "  progress: false\n")
    return cfg


def frames_of(path):
    with av.open(str(path)) as c:
        return [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]


@pytest.mark.parametrize("fmt,codec", [("3.0", "av1"), ("2.1", "h264")])
def test_datagen_dataset_reads_back(tmp_path, run_fluxvla, fmt, codec):
    out = tmp_path / "ds"
    run_fluxvla("datagen", "sim", write_config(tmp_path, out, fmt, codec))
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == f"v{fmt}"
    assert info["fps"] == 20
    assert info["total_episodes"] == 2
    feats = info["features"]
    for key, shape in [("observation.state", [8]), ("observation.joint_state", [9]), ("action", [7]),
                       ("observation.privileged.object_poses", [7]), ("next.success", [1])]:
        assert feats[key]["shape"] == shape, key
    assert feats["observation.images.agentview"]["dtype"] == "video"
    assert "0 problems" in run_fluxvla("dataset", "validate", out).stdout
    report = json.loads((out / "meta" / "datagen_report.json").read_text())
    assert report["episodes"] == 2 and report["tasks"][0]["kept_seeds"] == [0, 1]
    # Parquet: every frame, episodes in order, the last frame of each episode is the success.
    if fmt == "3.0":
        tables = [pq.read_table(p) for p in sorted((out / "data").rglob("*.parquet"))]
    else:
        tables = [pq.read_table(p) for p in sorted((out / "data").rglob("episode_*.parquet"))]
    table = pa.concat_tables(tables)
    assert table.num_rows == info["total_frames"] == report["frames"]
    ep = table.column("episode_index").to_numpy()
    success = np.array(table.column("next.success").to_pylist(), dtype=bool)  # shape [1]: a scalar column
    for e in (0, 1):
        rows = np.nonzero(ep == e)[0]
        assert success[rows[-1]] and not success[rows[:-1]].any()
    actions = np.array(table.column("action").to_pylist())
    assert actions.shape[1] == 7 and np.abs(actions).max() <= 1.0 + 1e-6
    # Videos: one frame per row per camera, 64x64, not blank.
    if fmt == "3.0":
        videos = sorted((out / "videos" / "observation.images.agentview").rglob("*.mp4"))
        decoded = [f for v in videos for f in frames_of(v)]
    else:
        decoded = [f for e in (0, 1)
                   for f in frames_of(next((out / "videos").rglob(f"observation.images.agentview/episode_{e:06d}.mp4")))]
    assert len(decoded) == table.num_rows
    assert decoded[0].shape == (64, 64, 3) and decoded[0].std() > 5


def test_view_and_record_outputs_open(tmp_path, run_fluxvla):
    png = tmp_path / "f.png"
    run_fluxvla("sim", "view", "cube_on_plate", "--seed", "2", "--out", png, "--size", "96")
    img = np.asarray(Image.open(png))
    assert img.shape == (96, 96, 3) and img.std() > 5
    mp4 = tmp_path / "e.mp4"
    proc = run_fluxvla("sim", "record", "lift_cube", "--seed", "1", "--out", mp4, "--size", "64")
    assert "success" in proc.stdout
    frames = frames_of(mp4)
    assert len(frames) > 10 and frames[0].shape == (64, 64, 3)


def test_bad_inputs_are_named_errors(tmp_path, run_fluxvla):
    proc = run_fluxvla("sim", "view", "lift_cub", "--out", tmp_path / "x.png", check=False)
    assert proc.returncode != 0 and "did you mean 'lift_cube'" in proc.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("datagen:\n  tasks: [nope.yaml]\n  out: x\n  episodes: 1\n  sede: 3\n")
    proc = run_fluxvla("datagen", "sim", bad, check=False)
    assert proc.returncode != 0 and "unknown option 'sede'" in proc.stderr and "did you mean 'seed'" in proc.stderr
