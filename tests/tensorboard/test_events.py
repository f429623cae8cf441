"""TensorBoard's own reader opens the event files `sdkre train` writes, with the log's values.

Run by .ci/run with the venv that has `tensorboard` installed; SDKRE_BIN names the binary.
"""

import json
import os
import subprocess

import pytest
from tensorboard.backend.event_processing import event_accumulator

SDKRE = os.environ.get("SDKRE_BIN", "target/release/sdkre")


def test_tensorboard_reads_every_row_of_the_log(tmp_path):
    out = tmp_path / "run"
    subprocess.run(
        [SDKRE, "train", "--task", "cart-pole", "--reward", "human", "--native",
         "--steps", "12288", "--envs", "16", "--out", str(out)],
        check=True, capture_output=True,
    )
    rows = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    assert len(rows) >= 2
    acc = event_accumulator.EventAccumulator(str(out / "tb"))
    acc.Reload()
    tags = acc.Tags()["scalars"]
    for unit in rows[0]["units"]:
        assert f"units/{unit}" in tags
    for tag in ("charts/tps", "charts/total_reward", "losses/value_loss"):
        assert tag in tags
    tps = acc.Scalars("charts/tps")
    assert [e.step for e in tps] == [r["env_steps"] for r in rows]
    assert [e.value for e in tps] == pytest.approx([r["tps"] for r in rows], rel=1e-6)
    loss = acc.Scalars("losses/value_loss")
    assert [e.value for e in loss] == pytest.approx(
        [r["losses"]["value"] for r in rows], rel=1e-6
    )
