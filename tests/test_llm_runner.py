"""The lean Llama runner gives the model's own logits bit for bit; thread policy; decoder split."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("transformers")

from saatt_mj.errors import ModelError  # noqa: E402
from saatt_mj.hypotheses.llm import (  # noqa: E402
    LLMSource,
    engine,  # noqa: E402
    loader,
)
from saatt_mj.hypotheses.llm.loader import Backend  # noqa: E402
from saatt_mj.hypotheses.llm.runner import HFRunner, LlamaRunner, make_runner  # noqa: E402
from saatt_mj.hypotheses.llm.threads import FreeCores, decode_threads  # noqa: E402


@pytest.fixture(scope="module")
def tokenizer():
    try:
        return loader.load_tokenizer(None)
    except ModelError as exc:  # pragma: no cover - the wheel is a dependency
        pytest.skip(str(exc))


def _tiny_llama(vocab: int, dtype=torch.float32, seed: int = 0):
    from transformers import LlamaConfig, LlamaForCausalLM

    torch.manual_seed(seed)
    cfg = LlamaConfig(
        vocab_size=vocab,
        hidden_size=64,
        intermediate_size=96,
        num_hidden_layers=2,
        num_attention_heads=4,
        num_key_value_heads=2,
        max_position_embeddings=4096,
        tie_word_embeddings=True,
    )
    return LlamaForCausalLM(cfg).to(dtype).eval()


def _random_session(a, b, rng: np.random.Generator, vocab: int, steps: int = 10) -> int:
    """Drive two runners through the same engine-like sequence; (forwards whose logits
    differ, largest logit difference)."""
    differing, largest = 0, 0.0
    ca, cb = a.new_cache(), b.new_cache(8)  # a tiny capacity: the static cache must grow
    prefix = rng.integers(1, vocab, size=int(rng.integers(5, 40))).tolist()
    la, ma = a.forward([prefix], [0], None, ca)
    lb, mb = b.forward([prefix], [0], None, cb)
    differing += not torch.equal(la[0], lb[0])
    largest = max(largest, float((la[0] - lb[0]).abs().max()))
    pos = [len(prefix)]
    for step in range(steps):
        rows = ma.shape[0]
        if step in (1, 4, 7):  # split / drop / repeat rows, as sampling does
            sel = torch.tensor(sorted(rng.integers(0, rows, size=int(rng.integers(1, 4))).tolist()))
            ca.select(sel)
            cb.select(sel)
            ma, mb = ma[sel], mb[sel]
            pos = [pos[i] for i in sel.tolist()]
        chunks = [
            rng.integers(1, vocab, size=int(rng.choice([1, 1, 2, 5]))).tolist()
            for _ in range(ma.shape[0])
        ]
        n_out = [int(rng.integers(1, len(c) + 1)) for c in chunks]
        la, ma = a.forward(chunks, pos, ma, ca, n_out)
        lb, mb = b.forward(chunks, pos, mb, cb, n_out)
        differing += not all(torch.equal(x, y) for x, y in zip(la, lb, strict=True))
        largest = max(largest, *(float((x - y).abs().max()) for x, y in zip(la, lb, strict=True)))
        if rng.random() < 0.4:  # a rejected draft column is masked out afterwards
            r = int(rng.integers(0, ma.shape[0]))
            ma[r, -1] = 0
            mb[r, -1] = 0
        pos = [p + len(c) for p, c in zip(pos, chunks, strict=True)]
    return differing, largest


@pytest.mark.parametrize("dtype", ["float32", "bfloat16"])
def test_lean_llama_runner_gives_the_models_logits(dtype):
    """Bit for bit in bf16 (the engine's dtype). In float32 the one place the lean runner
    calls another SDPA kernel (one-token queries with nothing masked: packed GQA, not
    ``enable_gqa``) may round the last bit differently."""
    vocab = 300
    model = _tiny_llama(vocab, getattr(torch, dtype))
    hf, lean = HFRunner(model, None), LlamaRunner(model, None)
    rng = np.random.default_rng(3)
    with torch.inference_mode():
        results = [_random_session(hf, lean, rng, vocab) for _ in range(4)]
    if dtype == "bfloat16":
        assert sum(d for d, _ in results) == 0
    else:
        assert max(x for _, x in results) <= 1e-6


def test_lean_runner_is_checked_before_use():
    model = _tiny_llama(200)
    assert LlamaRunner.supports(model) is None
    assert make_runner(model, None).name == "llama"
    assert make_runner(model, None, lean=False).name == "hf"
    # a model the lean runner does not reproduce falls back to the model's own forward
    broken = _tiny_llama(200)
    broken.config.rms_norm_eps = 0.5  # the lean runner reads it; the layers keep theirs
    assert make_runner(broken, None).name == "hf"


def test_decoder_gives_the_same_answers_on_either_runner(tokenizer):
    """Whole calls (forced skeleton, splits, speculative rationale) through both runners."""
    from saatt_mj.hypotheses.base import Scene
    from saatt_mj.types import Observation, PedestrianState, WheelchairState

    model = _tiny_llama(len(tokenizer), torch.float32, seed=1)
    peds = (PedestrianState(0, 3.0, 5.0, 0.0, 0.0), PedestrianState(1, 6.0, 4.5, -0.5, 0.0))
    obs = Observation(
        step=20,
        t_s=2.0,
        wheelchair=WheelchairState(4.7, 1.3, 1.4, 0.5, 0.0),
        pedestrians=peds,
        goal=(5.6, 8.5),
        room_width_m=10.0,
        room_height_m=10.0,
    )
    scene = Scene(obs=obs, history=(obs,), seed=0, call_index=0)
    records = {}
    for lean in (False, True):
        backend = Backend(model=model, tokenizer=tokenizer, model_id="tiny", source="test")
        dec = engine.decoder_for(backend, lean=lean)
        assert dec.runner.name == ("llama" if lean else "hf")
        rec = LLMSource(backend=backend).generate(scene, 8, 1.0, np.random.default_rng(5)).record
        records[lean] = rec
        engine._DECODERS.pop(model, None)
    assert records[True]["raw"] == records[False]["raw"]
    assert records[True]["forward_calls"] == records[False]["forward_calls"]
    assert records[True]["runner"] == "llama" and records[False]["runner"] == "hf"


def test_decode_threads_never_exceed_the_free_cores():
    assert decode_threads(2, 2.0) == 2
    assert decode_threads(2, 1.0) == 1
    assert decode_threads(2, 0.0) == 1
    assert decode_threads(1, 2.0) == 1
    assert decode_threads(4, 2.5) == 2
    assert decode_threads(4, 2.9) == 3  # a core busy a tenth of the time counts as free
    fc = FreeCores(cores=2, min_window_s=0.0)
    x = 0.0
    for i in range(200_000):  # some own CPU time: it must not count as another process's
        x += i * 0.5
    assert 0.0 <= fc.free() <= 2.0


def test_cache_hits_only_with_the_same_numerics(tokenizer, tmp_path):
    from saatt_mj.hypotheses.base import Scene
    from saatt_mj.types import Observation, PedestrianState, WheelchairState

    model = _tiny_llama(len(tokenizer), torch.float32, seed=2)
    backend = Backend(model=model, tokenizer=tokenizer, model_id="tiny2", source="test")
    obs = Observation(
        step=5,
        t_s=0.5,
        wheelchair=WheelchairState(5.0, 1.0, 1.57, 0.5, 0.0),
        pedestrians=(PedestrianState(0, 5.0, 5.0, 0.0, 0.0),),
        goal=(5.0, 9.0),
        room_width_m=10.0,
        room_height_m=10.0,
    )
    scene = Scene(obs=obs, history=(obs,), seed=0, call_index=0)
    src = LLMSource(backend=backend, llm_cache=tmp_path)
    n = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        assert src.generate(scene, 4, 0.7, np.random.default_rng(0)).record["cache"] == "miss"
        assert src.generate(scene, 4, 0.7, np.random.default_rng(0)).record["cache"] == "hit"
        torch.set_num_threads(2)  # another blocking of the prefill's products: recompute
        assert src.generate(scene, 4, 0.7, np.random.default_rng(0)).record["cache"] == "miss"
    finally:
        torch.set_num_threads(n)
        engine._DECODERS.pop(model, None)


_ONE_CALL = """
import json, sys
import numpy as np, torch
sys.path.insert(0, sys.argv[1])
import test_llm_runner as t
from saatt_mj.hypotheses.base import Scene
from saatt_mj.hypotheses.llm import LLMSource, loader
from saatt_mj.hypotheses.llm.loader import Backend
from saatt_mj.types import Observation, PedestrianState, WheelchairState
tok = loader.load_tokenizer(None)
peds = tuple(PedestrianState(i, 2.0 + i, 5.0 + 0.3 * i, 0.4, -0.2) for i in range(3))
obs = Observation(step=20, t_s=2.0, wheelchair=WheelchairState(4.7, 1.3, 1.4, 0.5, 0.0),
                  pedestrians=peds, goal=(5.6, 8.5), room_width_m=10.0, room_height_m=10.0)
backend = Backend(model=t._tiny_llama(len(tok), torch.float32, seed=3), tokenizer=tok,
                  model_id="tiny3", source="test")
src = LLMSource(backend=backend, max_rationale_tokens=12)
rec = src.generate(Scene(obs=obs, history=(obs,), seed=0, call_index=0), 8, 1.5,
                   np.random.default_rng(5)).record
print(json.dumps(rec["raw"]))
"""


def test_a_call_gives_the_same_answers_under_any_string_hash_seed(tokenizer):
    """Worker processes hash strings with different seeds; the samples may not follow.

    The schema enforcer walks sets of characters, so the order of its allowed-token
    lists changed with ``PYTHONHASHSEED``, and the draws are made over that order.
    """
    import os
    import subprocess
    import sys
    from pathlib import Path

    outs = set()
    for hash_seed in ("1", "2", "3", "4"):
        env = {**os.environ, "PYTHONHASHSEED": hash_seed, "OMP_NUM_THREADS": "1"}
        done = subprocess.run(
            [sys.executable, "-c", _ONE_CALL, str(Path(__file__).parent)],
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert done.returncode == 0, done.stderr[-2000:]
        outs.add(done.stdout.strip().splitlines()[-1])
    assert len(outs) == 1, outs


def test_the_output_layer_can_be_computed_for_the_needed_ids_only():
    """``out_ids``: the logits of the ids named anywhere in the step (as the whole output
    layer gives them, to float rounding), -inf for every other id; more ids than
    HEAD_SUBSET_MAX: all logits."""
    from saatt_mj.hypotheses.llm import runner as runner_mod

    model = _tiny_llama(300, seed=2)
    lean = LlamaRunner(model, None)
    prefix = [5, 17, 42, 99, 150, 7]
    with torch.inference_mode():
        full, _ = lean.forward([prefix, prefix[:4]], [0, 0], None, _two_rows(lean), [2, 1])
        ids = [
            [torch.tensor([3, 42, 299]), torch.tensor([], dtype=torch.long)],
            [torch.tensor([8])],
        ]
        part, _ = lean.forward([prefix, prefix[:4]], [0, 0], None, _two_rows(lean), [2, 1], ids)
        assert torch.allclose(part[0][0, [3, 42, 299]], full[0][0, [3, 42, 299]], atol=1e-5)
        assert torch.allclose(part[1][0, 8], full[1][0, 8], atol=1e-5)
        union = torch.tensor([3, 8, 42, 299])
        for logits in (part[0][0], part[0][1], part[1][0]):
            assert torch.equal(torch.isfinite(logits).nonzero().flatten(), union)
        many = [[torch.arange(300)] * 2, [torch.arange(300)]]
        old = runner_mod.HEAD_SUBSET_MAX
        runner_mod.HEAD_SUBSET_MAX = 100
        try:
            every, _ = lean.forward(
                [prefix, prefix[:4]], [0, 0], None, _two_rows(lean), [2, 1], many
            )
        finally:
            runner_mod.HEAD_SUBSET_MAX = old
        assert all(torch.equal(a, b) for a, b in zip(every, full, strict=True))
        with pytest.raises(ValueError, match="out_ids name"):
            lean.forward([prefix], [0], None, lean.new_cache(16), [1], [[]])


def _two_rows(runner):
    cache = runner.new_cache(16)
    cache.select(torch.tensor([0, 0]))
    return cache
