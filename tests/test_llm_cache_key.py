"""The replay-cache key: a changed model, setting or numerics is a miss, never a stale hit."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from saatt_mj.hypotheses.llm import model_key  # noqa: E402
from saatt_mj.hypotheses.llm.engine import numerics_key  # noqa: E402


def test_a_retrained_checkpoint_of_the_same_shape_is_another_model(tmp_path):
    d = tmp_path / "my-model"
    d.mkdir()
    (d / "config.json").write_text("{}")
    weights = d / "model.safetensors"
    weights.write_bytes(b"\x00" * 4096)
    first = model_key(d)
    assert model_key(d) == first  # stable
    weights.write_bytes(b"\x01" * 4096)  # same size, other weights
    assert model_key(d) != first
    gguf = tmp_path / "m.gguf"
    gguf.write_bytes(b"GGUF" + b"\x00" * 100)
    k1 = model_key(gguf)
    gguf.write_bytes(b"GGUF" + b"\x02" * 100)
    assert model_key(gguf) != k1


def test_numerics_name_the_thread_count_and_torch():
    n = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        one = numerics_key()
        torch.set_num_threads(2)
        two = numerics_key()
    finally:
        torch.set_num_threads(n)
    assert one["threads"] == 1 and two["threads"] == 2
    assert one["torch"] == torch.__version__
