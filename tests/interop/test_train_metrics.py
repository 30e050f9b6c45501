"""TensorBoard event files written by train::MetricsLog, read by the `tensorboard` package.

The tool logs step s: loss = 1 / (s + 1), lr = 1e-4 s, grad_norm = 0.5 s. TensorBoard's own
reader (EventFileLoader for the TFRecord framing, EventAccumulator for the protobufs) must see
every scalar at its step, and metrics.jsonl must hold the same values. (TensorBoard's
TensorFlow-free reader does not verify record CRCs, so the CRC-32C itself is checked against
its published check value in tests/train/train_store_test.cc.)
"""
import json
import subprocess

import pytest

from conftest import BUILD_DIR

pytest.importorskip("tensorboard")
from tensorboard.backend.event_processing import event_accumulator, event_file_loader  # noqa: E402


def test_tensorboard_reads_our_event_file(tmp_path):
    tool = BUILD_DIR / "tests" / "train" / "metrics_tool"
    if not tool.exists():
        pytest.skip(f"{tool} not built")
    events = subprocess.run([str(tool), str(tmp_path), "25"], check=True, capture_output=True,
                            text=True).stdout.strip()
    # Raw records: the CRC-checking loader yields the file_version event then one per step.
    raw = list(event_file_loader.EventFileLoader(events).Load())
    assert raw[0].file_version == "brain.Event:2"
    assert len(raw) == 26
    acc = event_accumulator.EventAccumulator(str(tmp_path))
    acc.Reload()
    assert sorted(acc.Tags()["scalars"]) == ["grad_norm", "loss", "lr"]
    loss = acc.Scalars("loss")
    assert [e.step for e in loss] == list(range(25))
    for e in loss:
        assert e.value == pytest.approx(1.0 / (e.step + 1), rel=1e-6)
    assert acc.Scalars("lr")[10].value == pytest.approx(1e-3, rel=1e-6)
    rows = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == list(range(25))
    assert rows[3]["grad_norm"] == 1.5
