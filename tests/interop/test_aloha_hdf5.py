"""ALOHA HDF5 episodes (written with h5py in the layout of the act / aloha recording scripts)
converted by `fluxvla dataset from-hdf5`: values, camera frames (raw and JPEG-compressed),
episode order, recorded conventions, and errors that name the file and field."""
import json

import numpy as np
import pytest

h5py = pytest.importorskip("h5py")
pytest.importorskip("av")
Image = pytest.importorskip("PIL.Image")

T_LENGTHS = {"episode_0.hdf5": 12, "episode_2.hdf5": 9, "episode_10.hdf5": 7}
H, W = 64, 96


def frame(episode, t, camera):
    img = np.zeros((H, W, 3), dtype=np.uint8)
    img[..., 0] = (np.arange(W) * 2 + 5 * camera) % 256
    img[..., 1] = (np.arange(H)[:, None] * 3) % 256
    img[0:16, 0:16] = 10 + 20 * ((episode * 20 + t) % 12)
    return img


def write_episode(path, episode, t, compressed):
    qpos = (np.arange(t * 14).reshape(t, 14) + 1000 * episode).astype(np.float64) / 100
    with h5py.File(path, "w") as f:
        f.attrs["sim"] = True
        f.attrs["compress"] = compressed
        obs = f.create_group("observations")
        obs.create_dataset("qpos", data=qpos)
        obs.create_dataset("qvel", data=qpos * 0.5)
        f.create_dataset("action", data=-qpos)
        images = obs.create_group("images")
        if not compressed:
            for c, cam in enumerate(["cam_high", "cam_left_wrist"]):
                images.create_dataset(cam, data=np.stack([frame(episode, i, c) for i in range(t)]))
        else:
            import io
            lengths = np.zeros((2, t), dtype=np.int64)
            rows = {}
            for c, cam in enumerate(["cam_high", "cam_left_wrist"]):
                encoded = []
                for i in range(t):
                    buf = io.BytesIO()
                    Image.fromarray(frame(episode, i, c)).save(buf, format="JPEG", quality=95)
                    encoded.append(np.frombuffer(buf.getvalue(), dtype=np.uint8))
                    lengths[c, i] = len(encoded[-1])
                width = max(len(e) for e in encoded) + 17  # padded like the aloha scripts
                rows[cam] = np.stack([np.pad(e, (0, width - len(e))) for e in encoded])
            for cam, data in rows.items():
                images.create_dataset(cam, data=data)
            f.create_dataset("compress_len", data=lengths)
    return qpos


@pytest.mark.parametrize("compressed", [False, True])
def test_conversion_values_frames_and_conventions(tmp_path, run_fluxvla, compressed):
    src = tmp_path / "hdf5"
    src.mkdir()
    qpos = {}
    for name, t in T_LENGTHS.items():
        episode = int(name.split("_")[1].split(".")[0])
        qpos[episode] = write_episode(src / name, episode, t, compressed)
    out = tmp_path / "lerobot"
    run_fluxvla("dataset", "from-hdf5", out, src, "--task", "transfer the cube")
    info = json.loads((out / "meta/info.json").read_text())
    assert info["robot_type"] == "aloha" and info["fps"] == 50
    assert info["fluxvla"]["camera_names"] == ["cam_high", "cam_left_wrist"]
    assert info["fluxvla"]["arm_order"] == "left,right" and len(info["fluxvla"]["joint_names"]) == 14
    assert info["features"]["observation.state"]["names"][0] == "left_waist"
    assert info["features"]["observation.images.cam_high"]["shape"] == [H, W, 3]
    meta = json.loads(run_fluxvla("dataset", "info", out, "--json").stdout)
    assert [e["length"] for e in meta["episodes"]] == [12, 9, 7]  # natural order: 0, 2, 10
    assert meta["tasks"] == ["transfer the cube"]
    for index, episode in enumerate([0, 2, 10]):
        dump = tmp_path / f"frames_{index}"
        run_fluxvla("dataset", "frames", out, "--episode", index, "--frames", "0,5", "--save-dir", dump)
        np.testing.assert_array_equal(np.load(dump / "observation.state.npy"), qpos[episode][[0, 5]].astype(np.float32))
        np.testing.assert_array_equal(np.load(dump / "action.npy"), -qpos[episode][[0, 5]].astype(np.float32))
        np.testing.assert_array_equal(np.load(dump / "observation.velocity.npy"), (qpos[episode][[0, 5]] * 0.5).astype(np.float32))
        video = np.load(dump / "observation.images.cam_high.npy")
        for row, t in enumerate([0, 5]):
            assert round((video[row, 4:12, 4:12, 1].mean() - 10) / 20) == (episode * 20 + t) % 12
    assert json.loads(run_fluxvla("dataset", "validate", out, "--json").stdout)["ok"]


def test_mapping_file_and_errors_name_the_field(tmp_path, run_fluxvla):
    src = tmp_path / "hdf5"
    src.mkdir()
    write_episode(src / "episode_0.hdf5", 0, 8, False)
    with h5py.File(src / "episode_1.hdf5", "w") as f:  # action has the wrong number of rows
        obs = f.create_group("observations")
        obs.create_dataset("qpos", data=np.zeros((8, 14)))
        obs.create_dataset("qvel", data=np.zeros((8, 14)))
        f.create_dataset("action", data=np.zeros((7, 14)))
        obs.create_group("images").create_dataset("cam_high", data=np.zeros((8, H, W, 3), dtype=np.uint8))
    mapping = tmp_path / "mapping.yaml"
    mapping.write_text("task: fold\nvelocity: null\ncameras: {cam_high: /observations/images/cam_high}\nfps: 25\n")
    proc = run_fluxvla("dataset", "from-hdf5", tmp_path / "out", src, "--mapping", mapping, check=False)
    assert proc.returncode == 1
    assert "episode_1.hdf5" in proc.stderr and "'/action'" in proc.stderr and "expected [8, 14]" in proc.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("task: fold\ncamras: {}\n")
    proc = run_fluxvla("dataset", "from-hdf5", tmp_path / "out2", src / "episode_0.hdf5", "--mapping", bad, check=False)
    assert proc.returncode == 1 and "camras" in proc.stderr and "did you mean 'cameras'?" in proc.stderr
    proc = run_fluxvla("dataset", "from-hdf5", tmp_path / "out3", src / "episode_0.hdf5", check=False)
    assert proc.returncode == 1 and "task" in proc.stderr
    ok = run_fluxvla("dataset", "from-hdf5", tmp_path / "out4", src / "episode_0.hdf5", "--mapping", mapping)
    info = json.loads((tmp_path / "out4/meta/info.json").read_text())
    assert info["fps"] == 25 and "observation.velocity" not in info["features"]
    assert list(k for k in info["features"] if k.startswith("observation.images")) == ["observation.images.cam_high"]
