"""Every policy family end to end through the CLI on the synthetic reach data: train a few steps
from its reference config, export the artifact, rebuild the policy from the artifact alone to
predict a chunk on recorded frames (twice: deterministic), and run the offline evaluator.

This is the integration check that each family's config, ModelEnv, artifact and inference path
fit together; the families' numerical acceptance tests are C++ (tests/models/*policy*_test.cc).
"""
import json
import math
import subprocess

import pytest

from conftest import SOURCE_DIR

CONFIGS = {  # family: (reference config, registered model type)
    "mlp": ("configs/mlp/mlp_tiny_synthetic.yaml", "MlpPolicy"),
    "flow": ("configs/flow/flow_tiny_synthetic.yaml", "FlowMatchingPolicy"),
    "pi0": ("configs/pi0/pi0_tiny_synthetic.yaml", "Pi0Policy"),
    "pi05": ("configs/pi0/pi05_tiny_synthetic.yaml", "Pi0Policy"),
    "openvla": ("configs/openvla/openvla_tiny_synthetic.yaml", "AutoregressivePolicy"),
}


@pytest.fixture(scope="module")
def dataset(fluxvla_bin, tmp_path_factory):
    root = tmp_path_factory.mktemp("families") / "synthetic"
    subprocess.run([str(fluxvla_bin), "datagen", "synthetic", str(root), "--episodes", "12", "--length", "30"],
                   check=True, capture_output=True)
    return root


def run(cmd):
    proc = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, cwd=SOURCE_DIR)
    assert proc.returncode == 0, f"{' '.join(map(str, cmd))} failed ({proc.returncode}):\n{proc.stderr}"
    return proc


@pytest.mark.parametrize("family", sorted(CONFIGS))
def test_family_trains_exports_predicts_and_evaluates(fluxvla_bin, dataset, tmp_path, family):
    run_dir = tmp_path / "run"
    config, model_type = CONFIGS[family]
    run([fluxvla_bin, "train", config, "--run-dir", run_dir, "--no-eval", "--set", f"dataset_root={dataset}",
         "--set", "train.max_steps=20", "--set", "train.log_every_steps=10", "--set", "train.checkpoint.every_steps=0"])
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    assert rows and all(math.isfinite(r["loss"]) for r in rows)
    art = run_dir / "artifact"
    assert json.loads((art / "manifest.json").read_text())["model_type"] == model_type
    predict = [fluxvla_bin, "artifact", "predict", art, "--dataset", dataset, "--episode", "11", "--frame", "9"]
    first = json.loads(run(predict).stdout)["action"]
    assert len(first) == 8 and all(len(step) == 6 and all(math.isfinite(v) for v in step) for step in first)
    assert json.loads(run(predict).stdout)["action"] == first  # seeded sampling: deterministic
    out = tmp_path / "eval"
    run([fluxvla_bin, "eval", art, "--out", out, "--set", f"dataset_root={dataset}"])
    summary = json.loads((out / "summary.json").read_text())
    assert math.isfinite(summary["l1_mean"]) and summary["samples"] > 0
