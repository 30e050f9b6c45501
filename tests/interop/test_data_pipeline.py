"""The sample pipeline against an independent Python reimplementation of its spec.

A v3.0 dataset is recorded by tests/data/tools/lerobot_write_tool (3 episodes of 10, 13, 16
frames at 30 fps; state_t[d] = 100 e + t + d / 10, action = -state; tasks "pick the cube" /
"place the cube"). Python reads the parquet files with pyarrow and recomputes:
- statistics with numpy (mean, population std, min, max, np.quantile linear) -> `fluxvla data stats`;
- LeRobot's delta_timestamps windows (clamp to the episode, `_is_pad`), mean_std / quantile
  normalization with eps 1e-6, zero padding to a max dim with its mask, the pi0.5 prompt
  (np.digitize over linspace(-1, 1, 257)[:-1]) and its tokenization by the `tokenizers` package
  -> `fluxvla data preview --json --inference`.
"""
import json
import subprocess

import numpy as np
import pyarrow.parquet as pq
import pytest

from conftest import BUILD_DIR

tk = pytest.importorskip("tokenizers")
from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers  # noqa: E402

EPS = 1e-6
FPS = 30
HISTORY = [-2, -1, 0]  # frames
HORIZON = 5


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    tool = BUILD_DIR / "tests" / "data" / "lerobot_write_tool"
    if not tool.exists():
        pytest.skip(f"{tool} not built")
    root = tmp_path_factory.mktemp("pipeline") / "ds"
    subprocess.run([str(tool), str(root), "v3.0", "3"], check=True, capture_output=True)
    return root


@pytest.fixture(scope="module")
def frames(dataset):
    tables = [pq.read_table(p) for p in sorted((dataset / "data").rglob("*.parquet"))]
    rows = {name: np.concatenate([np.asarray(t.column(name).to_pylist()) for t in tables])
            for name in ["observation.state", "action", "episode_index", "frame_index", "task_index"]}
    order = np.lexsort((rows["frame_index"], rows["episode_index"]))
    return {k: v[order] for k, v in rows.items()}


@pytest.fixture(scope="module")
def tokenizer_file(tmp_path_factory):
    tok = Tokenizer(models.BPE())
    tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tok.decoder = decoders.ByteLevel()
    trainer = trainers.BpeTrainer(vocab_size=400, special_tokens=["<pad>", "<bos>"], show_progress=False,
                                  initial_alphabet=pre_tokenizers.ByteLevel.alphabet())
    corpus = [f"Task: pick the cube, State: {i} {2 * i} {i % 7};\nAction: " for i in range(300)]
    tok.train_from_iterator(corpus, trainer)
    path = tmp_path_factory.mktemp("tok") / "tokenizer.json"
    tok.save(str(path))
    return path, Tokenizer.from_file(str(path))


def write_config(path, dataset, tokenizer_path, stats_source="compute"):
    path.write_text(f"""
data:
  dataset:
    type: LeRobotDataset
    root: {dataset}
    delta_timestamps: {{observation.state: [{', '.join(str(h / FPS) for h in HISTORY)}]}}
    action_horizon: {HORIZON}
  stats_source: {stats_source}
  transforms:
    - {{type: Normalize, modes: {{observation.state: mean_std, action: quantile}}}}
    - {{type: PromptTemplate, template: task_state}}   # before padding, as openpi's pi0.5 pipeline
    - {{type: PadDim, dims: {{observation.state: 8, action: 8}}}}
    - type: Tokenize
      tokenizer: {{type: ByteLevelBPE, tokenizer_path: {tokenizer_path}, bos_token: "<bos>", pad_token: "<pad>"}}
      max_length: 64
  collator:
    type: DictCollator
    stack: ['observation.*', 'action*', 'lang.*', episode_index, frame_index, index, timestamp]
  loader: {{batch_size: 4, num_workers: 0}}
""")
    return path


def numpy_stats(x):
    return {"mean": x.mean(0), "std": x.std(0), "min": x.min(0), "max": x.max(0),
            **{f"q{int(round(q * 100)):02d}": np.quantile(x, q, axis=0) for q in (0.01, 0.10, 0.50, 0.90, 0.99)}}


def test_computed_statistics_match_numpy(run_fluxvla, dataset, frames, tokenizer_file, tmp_path):
    cfg = write_config(tmp_path / "c.yaml", dataset, tokenizer_file[0])
    run_fluxvla("data", "stats", cfg, "--out", tmp_path / "stats.json")
    stats = json.loads((tmp_path / "stats.json").read_text())["groups"]["default"]
    for key in ["observation.state", "action"]:
        ref = numpy_stats(frames[key].astype(np.float64))
        assert stats[key]["count"] == len(frames[key])
        for name, value in ref.items():
            # The engine reads float32 values; numpy here sees the same float32 values widened.
            np.testing.assert_allclose(stats[key][name], value, rtol=0, atol=1e-9, err_msg=f"{key} {name}")


def reference_sample(frames, stats, tok, index):
    ep, fr = frames["episode_index"], frames["frame_index"]
    e, t = ep[index], fr[index]
    rows = np.flatnonzero(ep == e)
    length = len(rows)

    def window(key, offsets):
        idx = np.clip(t + np.asarray(offsets), 0, length - 1)
        pad = (t + np.asarray(offsets) < 0) | (t + np.asarray(offsets) >= length)
        return frames[key][rows[idx]].astype(np.float32), pad

    state, state_pad = window("observation.state", HISTORY)
    action, action_pad = window("action", range(HORIZON))
    s, a = stats["observation.state"], stats["action"]
    state_n = ((state.astype(np.float64) - s["mean"]) / (np.asarray(s["std"]) + EPS)).astype(np.float32)
    action_n = (2 * (action.astype(np.float64) - a["q01"]) / (np.asarray(a["q99"]) - a["q01"] + EPS) - 1).astype(np.float32)
    pad = lambda x: np.concatenate([x, np.zeros(x.shape[:-1] + (8 - x.shape[-1],), np.float32)], axis=-1)
    tasks = ["pick the cube", "place the cube"]
    task = tasks[e % 2]
    bins = np.digitize(state_n[-1], np.linspace(-1, 1, 257)[:-1]) - 1
    bins = np.clip(bins, 0, 255)
    prompt = f"Task: {task.strip()}, State: {' '.join(map(str, bins))};\nAction: "
    ids = [tok.token_to_id("<bos>")] + tok.encode(prompt).ids
    ids = ids[:64]
    mask = [True] * len(ids) + [False] * (64 - len(ids))
    ids = ids + [tok.token_to_id("<pad>")] * (64 - len(ids))
    return {"observation.state": pad(state_n), "observation.state_is_pad": state_pad, "action": pad(action_n),
            "action_is_pad": action_pad, "observation.state_dim_mask": np.arange(8) < 6, "prompt": prompt,
            "lang.tokens": np.asarray(ids), "lang.mask": np.asarray(mask)}


def test_transformed_samples_match_the_python_reference(run_fluxvla, dataset, frames, tokenizer_file, tmp_path):
    path, tok = tokenizer_file
    cfg = write_config(tmp_path / "c.yaml", dataset, path)
    run_fluxvla("data", "stats", cfg, "--out", tmp_path / "stats.json")
    stats = json.loads((tmp_path / "stats.json").read_text())["groups"]["default"]
    indices = [0, 1, 9, 10, 11, 12, 22, 23, 30, 38]  # episode starts and ends
    args = ["data", "preview", cfg, "--json", "--inference"]
    for i in indices:
        args += ["--index", str(i)]
    doc = json.loads(run_fluxvla(*args).stdout)
    assert doc["size"] == len(frames["episode_index"]) == 39
    for sample in doc["samples"]:
        ours = sample["transformed"]
        ref = reference_sample(frames, stats, tok, sample["index"])
        assert ours["prompt"] == ref["prompt"]
        for key, value in ref.items():
            if key == "prompt":
                continue
            got = np.asarray(ours[key]["data"]).reshape(ours[key]["shape"])
            if value.dtype == np.float32:
                np.testing.assert_allclose(got, value, rtol=0, atol=2e-6, err_msg=f"sample {sample['index']} {key}")
            else:
                np.testing.assert_array_equal(got, value.astype(got.dtype), err_msg=f"sample {sample['index']} {key}")


def test_batches_and_errors(run_fluxvla, dataset, tokenizer_file, tmp_path):
    cfg = write_config(tmp_path / "c.yaml", dataset, tokenizer_file[0])
    doc = json.loads(run_fluxvla("data", "preview", cfg, "--json", "--batch", "--index", "0").stdout)
    assert doc["batch"]["lang.tokens"]["shape"] == [4, 64]
    assert doc["batch"]["observation.state"]["shape"] == [4, 3, 8]
    assert len(doc["batch"]["task"]) == 4
    bad = run_fluxvla("data", "preview", cfg, "--set", "data.transforms[0].modes.action=median", check=False)
    assert bad.returncode != 0 and "data.transforms[0].modes.action" in bad.stderr
    missing = run_fluxvla("data", "preview", cfg, "--set", "data.dataset.root=/nonexistent/ds", check=False)
    assert missing.returncode != 0 and "/nonexistent/ds" in missing.stderr
