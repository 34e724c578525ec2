"""A stopped LoRA run resumes to the adapter an uninterrupted run trains (tiny model)."""

from __future__ import annotations

import random

import pytest

torch = pytest.importorskip("torch")

from saatt_mj.training import lora  # noqa: E402


def _tiny_lora_model():
    from peft import LoraConfig, get_peft_model
    from transformers import LlamaConfig, LlamaForCausalLM

    torch.manual_seed(0)
    conf = LlamaConfig(
        vocab_size=64,
        hidden_size=16,
        intermediate_size=32,
        num_hidden_layers=2,
        num_attention_heads=2,
        num_key_value_heads=1,
        max_position_embeddings=64,
    )
    lora_conf = LoraConfig(r=4, lora_alpha=8, target_modules=["q_proj", "v_proj", "down_proj"])
    return get_peft_model(LlamaForCausalLM(conf), lora_conf)


def _samples(n: int, seed: int) -> list[lora.Encoded]:
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        length = rng.randint(6, 14)
        ids = [rng.randrange(1, 64) for _ in range(length)]
        mask = [0] * 3 + [rng.randint(0, 1) for _ in range(length - 4)] + [1]
        out.append(lora.Encoded(ids, mask))
    return out


class _Stop(Exception):
    pass


def _stop_at_first_checkpoint(message: str) -> None:
    raise _Stop(message)


def _adapter(model) -> dict[str, torch.Tensor]:
    return {n: p.detach().clone() for n, p in model.named_parameters() if p.requires_grad}


@pytest.fixture()
def one_thread():
    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)


def test_a_stopped_run_resumes_to_the_uninterrupted_adapter(tmp_path, one_thread):
    data, held = _samples(20, 1), _samples(4, 2)
    cfg = lora.TrainConfig(
        batch_size=4, steps=9, warmup_steps=2, threads=1, checkpoint_every=5, state_every=2
    )
    whole = _tiny_lora_model()
    lora.train(whole, data, held, cfg, tmp_path / "whole", pad_id=0, log=lambda m: None)

    stopped = _tiny_lora_model()
    with pytest.raises(_Stop):  # killed at step 5: the last state is step 4's
        lora.train(stopped, data, held, cfg, tmp_path / "cut", 0, log=_stop_at_first_checkpoint)
    assert lora.load_state(tmp_path / "cut")["step"] == 4
    resumed = _tiny_lora_model()
    figures = lora.train(resumed, data, held, cfg, tmp_path / "cut", 0, lambda m: None, resume=True)
    assert figures["resumed_at_step"] == 4
    a, b = _adapter(whole), _adapter(resumed)
    assert a.keys() == b.keys()
    assert all(torch.equal(a[k], b[k]) for k in a)
    untrained = _adapter(_tiny_lora_model())
    assert not all(torch.equal(a[k], untrained[k]) for k in a)  # it trained
    rows = (tmp_path / "cut" / "loss.csv").read_text().splitlines()[1:]
    assert [int(r.split(",")[0]) for r in rows] == list(range(1, 10))
    whole_rows = (tmp_path / "whole" / "loss.csv").read_text().splitlines()[1:]
    strip = lambda rs: [r.rsplit(",", 1)[0] for r in rs]  # noqa: E731 (elapsed_s differs)
    assert strip(rows) == strip(whole_rows)


def test_a_state_of_other_settings_or_samples_is_refused(tmp_path, one_thread):
    data, held = _samples(12, 1), _samples(4, 2)
    cfg = lora.TrainConfig(batch_size=4, steps=2, warmup_steps=1, threads=1, state_every=1)
    lora.train(_tiny_lora_model(), data, held, cfg, tmp_path, 0, log=lambda m: None)
    other_lr = lora.TrainConfig(batch_size=4, steps=2, warmup_steps=1, threads=1, lr=5e-4)
    with pytest.raises(ValueError, match="lr"):
        lora.train(_tiny_lora_model(), data, held, other_lr, tmp_path, 0, resume=True)
    with pytest.raises(ValueError, match="training samples differ"):
        lora.train(_tiny_lora_model(), _samples(12, 3), held, cfg, tmp_path, 0, resume=True)
    # without --resume a saved state is ignored and the run starts again
    figures = lora.train(_tiny_lora_model(), data, held, cfg, tmp_path, 0, log=lambda m: None)
    assert figures["resumed_at_step"] is None


def test_train_resume_refuses_other_settings_before_generating_episodes(
    tmp_path, one_thread, capsys
):
    from saatt_mj import train

    cfg = lora.TrainConfig(batch_size=4, steps=1, warmup_steps=1, threads=1, state_every=1)
    lora.train(_tiny_lora_model(), _samples(8, 1), _samples(2, 2), cfg, tmp_path, 0, lambda m: 0)
    # the saved run had batch size 4; generating 1200 episodes first would take minutes
    assert train.main(["--out", str(tmp_path), "--resume", "--dtype", "float32"]) == 2
    err = capsys.readouterr().err
    assert "cannot resume" in err and "batch_size 4 -> 8" in err
    assert "to start again, delete" in err
    # the label rules are part of the run's settings: refused before generating too
    saved = lora.load_state(tmp_path)
    assert saved is not None
    saved["config"].update(batch_size=8, lr=1e-3, steps=450, warmup_steps=20, threads=2)
    saved["config"].update(rank=16, alpha=32, top_layers=16, seed=0, data="other data")
    torch.save(saved, tmp_path / "checkpoint" / lora.STATE_FILE)
    assert train.main(["--out", str(tmp_path), "--resume", "--dtype", "float32"]) == 2
    err = capsys.readouterr().err
    assert "data 'other data' -> 'saatt-train-scenes" in err
    assert f"labels {train.DEFAULT_LABELS}" in err


def test_a_garbled_state_file_is_refused_with_one_line(tmp_path, capsys):
    from saatt_mj import train

    state = tmp_path / "checkpoint" / lora.STATE_FILE
    state.parent.mkdir()
    state.write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="not a readable training state"):
        lora.load_state(tmp_path)
    assert train.main(["--out", str(tmp_path), "--resume", "--dtype", "float32"]) == 2
    assert "cannot resume" in capsys.readouterr().err
    torch.save({"step": 3}, state)  # readable, but not a whole state
    with pytest.raises(ValueError, match="not a training state of this version"):
        lora.load_state(tmp_path)


def test_resume_generates_again_when_the_written_samples_are_absent_or_garbled(tmp_path):
    import json

    from saatt_mj import train

    assert train._reuse_samples(tmp_path, "settings", 0) is None  # nothing written
    counts = tmp_path / train.COUNTS_FILE
    for text in ("not json", "[1, 2]", json.dumps({"data": "settings", "seed": 0})):
        counts.write_text(text)
        assert train._reuse_samples(tmp_path, "settings", 0) is None
    counts.write_text(json.dumps({"data": "settings", "seed": 0, "counts": {}}))
    assert train._reuse_samples(tmp_path, "settings", 0) is None  # no train.jsonl
    (tmp_path / "train.jsonl").write_text("")
    (tmp_path / "heldout.jsonl").write_text("")
    assert train._reuse_samples(tmp_path, "settings", 0) == ([], [], {})
    assert train._reuse_samples(tmp_path, "settings", 1) is None  # another draw seed
