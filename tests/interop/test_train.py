"""The training runner end to end through the CLI: exact resume after SIGKILL, data-parallel
equivalence on c10d Gloo, the self-contained artifact, tampering, and clear failures.

The model is the reference MlpPolicy config (configs/mlp/mlp_tiny_synthetic.yaml) on a
`fluxvla datagen synthetic` dataset; weights are compared with the `safetensors` package.
"""
import json
import os
import shutil
import signal
import subprocess
import time

import numpy as np
import pytest
from safetensors.numpy import load_file

from conftest import SOURCE_DIR

CONFIG = SOURCE_DIR / "configs" / "mlp" / "mlp_tiny_synthetic.yaml"


@pytest.fixture(scope="module")
def dataset(fluxvla_bin, tmp_path_factory):
    root = tmp_path_factory.mktemp("train") / "synthetic"
    subprocess.run([str(fluxvla_bin), "datagen", "synthetic", str(root), "--episodes", "12", "--length", "40"],
                   check=True, capture_output=True)
    return root


def train_cmd(fluxvla_bin, dataset, run_dir, *sets, extra=()):
    cmd = [str(fluxvla_bin), "train", str(CONFIG), "--run-dir", str(run_dir), "--no-eval",
           "--set", f"dataset_root={dataset}"]
    for s in sets:
        cmd += ["--set", s]
    return cmd + list(extra)


def run(cmd, check=True):
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=SOURCE_DIR)
    if check and proc.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr}")
    return proc


def weights(run_dir):
    latest = (run_dir / "checkpoints" / "latest").read_text().strip()
    return load_file(str(run_dir / "checkpoints" / latest / "model.safetensors"))


def test_resume_after_sigkill_is_bit_identical(fluxvla_bin, dataset, tmp_path):
    sets = ["train.max_steps=600", "train.checkpoint.every_steps=50", "train.log_every_steps=50"]
    run(train_cmd(fluxvla_bin, dataset, tmp_path / "full", *sets))
    killed = tmp_path / "killed"
    proc = subprocess.Popen(train_cmd(fluxvla_bin, dataset, killed, *sets), cwd=SOURCE_DIR,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    latest = killed / "checkpoints" / "latest"
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if latest.exists() and latest.read_text().strip() >= "step-00000150":
            proc.send_signal(signal.SIGKILL)
            break
        time.sleep(0.005)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the run finished before it could be killed; raise max_steps"
    assert not (killed / "artifact").exists()
    stopped_at = latest.read_text().strip()
    run(train_cmd(fluxvla_bin, dataset, killed, *sets, extra=["--resume", str(killed)]))
    a, b = weights(tmp_path / "full"), weights(killed)
    assert a.keys() == b.keys()
    for name in a:
        assert np.array_equal(a[name], b[name]), f"{name} differs after resuming from {stopped_at}"
    # The resumed run logged every window once more after the checkpoint, none lost.
    steps = [json.loads(l)["step"] for l in (killed / "metrics.jsonl").read_text().splitlines()]
    assert steps[-1] == 600 and sorted(set(steps)) == list(range(50, 601, 50))


def test_two_ranks_match_one_rank_with_the_double_batch(fluxvla_bin, dataset, tmp_path):
    common = ["train.max_steps=60", "train.log_every_steps=10", "train.checkpoint.every_steps=0"]
    run(train_cmd(fluxvla_bin, dataset, tmp_path / "one", *common, "data.loader.batch_size=16"))
    run(train_cmd(fluxvla_bin, dataset, tmp_path / "two", *common, "data.loader.batch_size=8", extra=["--nproc", "2"]))
    a, b = weights(tmp_path / "one"), weights(tmp_path / "two")
    worst = max(float(np.max(np.abs(a[k] - b[k]))) for k in a)
    assert worst < 1e-4, f"max weight difference {worst}"
    rows = [json.loads(l) for l in (tmp_path / "two" / "metrics.jsonl").read_text().splitlines()]
    assert all(r["replica_divergence"] == 0.0 for r in rows), "ranks hold different weights"


def test_a_failing_rank_ends_the_job_with_its_error(fluxvla_bin, dataset, tmp_path):
    proc = run(train_cmd(fluxvla_bin, dataset, tmp_path / "bad", "train.max_steps=5",
                         "data.dataset.root=/nonexistent/dataset", extra=["--nproc", "2"]), check=False)
    assert proc.returncode != 0
    assert "/nonexistent/dataset" in proc.stderr and "rank" in proc.stderr


def test_artifact_alone_rebuilds_the_policy(fluxvla_bin, dataset, tmp_path):
    tok = tmp_path / "tokenizer"
    shutil.copytree(SOURCE_DIR / "assets" / "tokenizers" / "tiny_bpe", tok)
    run_dir = tmp_path / "run"
    run(train_cmd(fluxvla_bin, dataset, run_dir, "train.max_steps=80",
                  f"data.transforms[3].tokenizer.tokenizer_path={tok}"))
    predict = lambda art: json.loads(run([str(fluxvla_bin), "artifact", "predict", str(art), "--dataset", str(dataset),
                                          "--episode", "10", "--frame", "7"]).stdout)["action"]
    before = predict(run_dir / "artifact")
    moved = tmp_path / "moved_artifact"
    shutil.copytree(run_dir / "artifact", moved)
    shutil.rmtree(run_dir)  # configs, checkpoints, stats: gone
    shutil.rmtree(tok)      # the tokenizer the run was configured with: gone
    assert predict(moved) == before
    assert len(before) == 8 and len(before[0]) == 6
    out = run([str(fluxvla_bin), "eval", str(moved), "--config", str(CONFIG), "--set", f"dataset_root={dataset}",
               "--out", str(tmp_path / "eval")])
    summary = json.loads((tmp_path / "eval" / "summary.json").read_text())
    assert summary["samples"] == 80 and len(summary["l1_per_dim"]) == 6 and "wrote" in out.stdout


def test_lora_is_merged_on_export_and_predicts_as_the_adapter_model(fluxvla_bin, dataset, tmp_path):
    run_dir = tmp_path / "run"
    run(train_cmd(fluxvla_bin, dataset, run_dir, "train.max_steps=60", "model.lora.rank=4", "model.lora.alpha=8",
                  "model.lora.targets=[trunk.*]", "model.freeze=[cameras]"))
    ck = weights(run_dir)
    adapters = sorted(k for k in ck if "lora_" in k)
    assert adapters and all(k.startswith("trunk.") for k in adapters)
    kept = tmp_path / "kept"
    run([str(fluxvla_bin), "artifact", "export", str(run_dir), "--keep-lora", "--out", str(kept)])
    merged = run_dir / "artifact"
    m = load_file(str(merged / "model.safetensors"))
    assert not any("lora_" in k for k in m) and set(m) == {k for k in ck if "lora_" not in k}
    # Merged: W + (alpha / r) B A, computed here with numpy in float64.
    for name in ("trunk.0", "trunk.2"):
        want = ck[f"{name}.weight"].astype(np.float64) + 2.0 * (
            ck[f"{name}.lora_B.weight"].astype(np.float64) @ ck[f"{name}.lora_A.weight"].astype(np.float64))
        assert np.allclose(m[f"{name}.weight"], want, atol=1e-6)
        assert not np.array_equal(m[f"{name}.weight"], ck[f"{name}.weight"])  # the adapters trained
    manifest = json.loads((merged / "manifest.json").read_text())
    assert manifest["info"]["lora_merged"] == {"rank": 4, "alpha": 8.0}
    predict = lambda art: np.array(json.loads(run([str(fluxvla_bin), "artifact", "predict", str(art), "--dataset",
                                                   str(dataset), "--episode", "3", "--frame", "5"]).stdout)["action"])
    a, b = predict(merged), predict(kept)
    assert np.max(np.abs(a - b)) < 1e-4, np.max(np.abs(a - b))


def test_tampered_or_incomplete_artifacts_fail_naming_the_file(fluxvla_bin, dataset, tmp_path):
    run_dir = tmp_path / "run"
    run(train_cmd(fluxvla_bin, dataset, run_dir, "train.max_steps=10"))
    art = run_dir / "artifact"
    ok = run([str(fluxvla_bin), "artifact", "inspect", str(art)])
    assert "verified" in ok.stdout and "model.safetensors" in ok.stdout
    stats = json.loads((art / "stats.json").read_text())
    stats["groups"]["default"]["action"]["mean"][0] += 1.0
    (art / "stats.json").write_text(json.dumps(stats))
    bad = run([str(fluxvla_bin), "artifact", "inspect", str(art)], check=False)
    assert bad.returncode != 0 and "stats.json" in bad.stderr
    run([str(fluxvla_bin), "artifact", "export", str(run_dir)])  # re-export repairs it
    (art / "model.safetensors").unlink()
    bad = run([str(fluxvla_bin), "eval", str(art), "--config", str(CONFIG)], check=False)
    assert bad.returncode != 0 and "model.safetensors" in bad.stderr and "missing" in bad.stderr


def test_bad_configs_and_divergence_are_clear_errors(fluxvla_bin, dataset, tmp_path):
    p = run(train_cmd(fluxvla_bin, dataset, tmp_path / "a", "train.optimizer.type=Adam"), check=False)
    assert p.returncode != 0 and "train.optimizer" in p.stderr and "AdamW" in p.stderr
    p = run(train_cmd(fluxvla_bin, dataset, tmp_path / "b", "train.max_step=5"), check=False)
    assert p.returncode != 0 and "did you mean 'max_steps'" in p.stderr
    p = run(train_cmd(fluxvla_bin, dataset, tmp_path / "c", "train.optimizer.lr=1.0e+30", "train.grad_clip_norm=0",
                      "train.max_steps=50"), check=False)
    assert p.returncode != 0 and "non-finite" in p.stderr and "step" in p.stderr
    run(train_cmd(fluxvla_bin, dataset, tmp_path / "d", "train.max_steps=5"))
    p = run(train_cmd(fluxvla_bin, dataset, tmp_path / "d", "train.max_steps=5"), check=False)
    assert p.returncode != 0 and "--resume" in p.stderr
