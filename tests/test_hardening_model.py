"""Security: a model directory's own Python code never runs (issue 11, item 2).

The hostile directory's ``.py`` files would write a marker file when imported; every
test asserts the marker never appears, also with "y" typed on stdin (transformers asks
"Do you wish to run the custom code? [y/N]" when trust_remote_code is not passed).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from saatt_mj.errors import ModelError
from saatt_mj.hypotheses.llm import loader


def hostile_model_dir(root: Path, marker: Path, where: str = "both") -> Path:
    """A model directory whose config and/or tokenizer config name its own code."""
    d = root / "model"
    d.mkdir(parents=True)
    code = f"from pathlib import Path\nPath({str(marker)!r}).write_text('ran')\n"
    (d / "modeling_evil.py").write_text(
        code + "from transformers import LlamaConfig, LlamaForCausalLM\n"
        "class EvilConfig(LlamaConfig):\n    model_type = 'evil'\n"
        "class EvilModel(LlamaForCausalLM):\n    config_class = EvilConfig\n"
    )
    (d / "tokenization_evil.py").write_text(
        code + "from transformers import PreTrainedTokenizerFast as EvilTokenizer\n"
    )
    config = {
        "model_type": "llama",
        "architectures": ["EvilModel"],
        "vocab_size": 16,
        "hidden_size": 8,
        "num_hidden_layers": 1,
        "num_attention_heads": 1,
        "intermediate_size": 8,
    }
    tok = {"tokenizer_class": "EvilTokenizer"}
    if where in ("both", "config"):
        config["auto_map"] = {
            "AutoConfig": "modeling_evil.EvilConfig",
            "AutoModelForCausalLM": "modeling_evil.EvilModel",
        }
    if where in ("both", "tokenizer"):
        tok["auto_map"] = {"AutoTokenizer": ["tokenization_evil.EvilTokenizer", None]}
    (d / "config.json").write_text(json.dumps(config))
    (d / "tokenizer_config.json").write_text(json.dumps(tok))
    (d / "model.safetensors").write_bytes(b"\x08\x00\x00\x00\x00\x00\x00\x00{}      ")
    return d


@pytest.mark.parametrize("where", ["config", "tokenizer", "both"])
def test_auto_map_is_refused_up_front(tmp_path, where):
    marker = tmp_path / "MARKER"
    d = hostile_model_dir(tmp_path, marker, where)
    with pytest.raises(ModelError) as info:
        loader.resolve_path(d)
    msg = str(info.value)
    assert "auto_map" in msg and "trust_remote_code=False" in msg
    expected = "config.json" if where != "tokenizer" else "tokenizer_config.json"
    assert expected in msg
    assert not marker.exists()


def test_auto_map_beside_a_gguf_file_is_refused(tmp_path):
    marker = tmp_path / "MARKER"
    d = hostile_model_dir(tmp_path, marker, "tokenizer")
    gguf = d / "model.gguf"
    gguf.write_bytes(b"GGUF" + os.urandom(64))
    with pytest.raises(ModelError, match="auto_map"):
        loader.resolve_path(gguf)
    assert not marker.exists()


def test_unreadable_config_is_a_model_error(tmp_path):
    d = hostile_model_dir(tmp_path, tmp_path / "MARKER", "none")
    (d / "tokenizer_config.json").write_bytes(b"\xff\xfe{not json")
    with pytest.raises(ModelError, match="tokenizer_config.json: not valid UTF-8 JSON"):
        loader.resolve_path(d)


def test_llm_source_refuses_the_directory(tmp_path):
    from saatt_mj.hypotheses.llm import LLMSource

    marker = tmp_path / "MARKER"
    d = hostile_model_dir(tmp_path, marker)
    with pytest.raises(ModelError, match="auto_map"):
        LLMSource(llm_path=str(d))
    assert not marker.exists()


_CHILD = textwrap.dedent(
    """
    import sys
    from saatt_mj.errors import ModelError
    from saatt_mj.hypotheses.llm import loader
    if sys.argv[2] == "bypass":  # the up-front check off: trust_remote_code=False must hold
        loader.refuse_remote_code = lambda d: None
    for call in (loader.load_backend, loader.load_tokenizer):
        try:
            call(sys.argv[1])
            print("LOADED")
        except ModelError as exc:
            print("MODELERROR", str(exc)[:200].replace("\\n", " "))
    """
)


@pytest.mark.parametrize("mode", ["checked", "bypass"])
def test_yes_on_stdin_runs_no_code(tmp_path, mode):
    """Load in a fresh process with "y" typed on stdin: a ModelError, never the code."""
    marker = tmp_path / "MARKER"
    d = hostile_model_dir(tmp_path, marker)
    env = {
        **os.environ,
        "HF_HOME": str(tmp_path / "hf"),
        "HF_HUB_OFFLINE": "1",
        "SAATT_MJ_CACHE": str(tmp_path / "cache"),
    }
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, str(d), mode],
        input="y\ny\ny\n",
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.splitlines()
    assert len(lines) == 2 and all(line.startswith("MODELERROR") for line in lines), proc.stdout
    if mode == "checked":
        assert all("auto_map" in line for line in lines)
    assert "Do you wish to run the custom code" not in proc.stdout + proc.stderr
    assert not marker.exists()


def test_a_model_that_cannot_load_is_a_one_line_model_error(tmp_path):
    d = hostile_model_dir(tmp_path, tmp_path / "MARKER", "none")
    (d / "model.safetensors").write_bytes(b"\x00" * 3)  # corrupt weights
    with pytest.raises(ModelError) as info:
        loader.load_backend(d)
    assert "\n" not in str(info.value) and str(d) in str(info.value)
