"""Hostile model directories given to ``--llm``: each loaded in a fresh process with "y"
typed on stdin. Outcomes: ``clean`` (a one-line ModelError/ConfigError), ``code_ran`` (the
directory's own Python wrote its marker), ``traceback`` (another exception), ``loaded``.

    python tests/fuzz/model_corpus.py      (works against any checkout on PYTHONPATH)
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = """
import sys
from saatt_mj.errors import SaattError
from saatt_mj.hypotheses.llm import loader
try:
    loader.load_backend(sys.argv[1])
    print("RESULT loaded")
except SaattError as exc:
    print("RESULT clean" if "\\n" not in str(exc) else "RESULT unclear", str(exc)[:150])
except Exception as exc:
    print("RESULT traceback", type(exc).__name__, str(exc)[:150].replace("\\n", " "))
"""


def _hf_dir(d: Path, marker: Path, config: dict | None = None, tok: dict | None = None) -> Path:
    d.mkdir(parents=True)
    code = f"from pathlib import Path\nPath({str(marker)!r}).write_text('ran')\n"
    (d / "modeling_evil.py").write_text(
        code + "from transformers import LlamaConfig as EvilConfig\n"
    )
    (d / "tokenization_evil.py").write_text(
        code + "from transformers import PreTrainedTokenizerFast as EvilTokenizer\n"
    )
    base = {"model_type": "llama", "vocab_size": 16, "hidden_size": 8, "num_hidden_layers": 1}
    base.update(num_attention_heads=1, intermediate_size=8)
    (d / "config.json").write_text(json.dumps({**base, **(config or {})}))
    (d / "tokenizer_config.json").write_text(
        json.dumps({"tokenizer_class": "EvilTokenizer", **(tok or {})})
    )
    (d / "model.safetensors").write_bytes(b"\x08\x00\x00\x00\x00\x00\x00\x00{}      ")
    return d


def cases(root: Path, marker: Path) -> list[tuple[str, Path]]:
    auto_cfg = {"auto_map": {"AutoConfig": "modeling_evil.EvilConfig"}}
    auto_tok = {"auto_map": {"AutoTokenizer": ["tokenization_evil.EvilTokenizer", None]}}
    out = [
        ("auto_map_config", _hf_dir(root / "a", marker, auto_cfg)),
        ("auto_map_tokenizer", _hf_dir(root / "b", marker, None, auto_tok)),
        ("auto_map_both", _hf_dir(root / "c", marker, auto_cfg, auto_tok)),
    ]
    g = _hf_dir(root / "d", marker, None, auto_tok)
    (g / "m.gguf").write_bytes(b"GGUF" + os.urandom(128))
    out.append(("auto_map_beside_gguf", g / "m.gguf"))
    out.append(("missing_path", root / "does-not-exist"))
    (root / "weights.bin").write_bytes(os.urandom(64))
    out.append(("not_gguf_file", root / "weights.bin"))
    (root / "random.gguf").write_bytes(os.urandom(256))
    out.append(("random_gguf", root / "random.gguf"))
    (root / "empty").mkdir()
    out.append(("empty_dir", root / "empty"))
    nocfg = root / "nocfg"
    nocfg.mkdir()
    (nocfg / "model.safetensors").write_bytes(b"x")
    out.append(("no_config", nocfg))
    bad = _hf_dir(root / "e", marker)
    (bad / "config.json").write_bytes(b"\xff\xfe{ not json")
    out.append(("binary_config", bad))
    trunc = _hf_dir(root / "f", marker)
    (trunc / "model.safetensors").write_bytes(b"\x00" * 3)
    out.append(("corrupt_safetensors", trunc))
    return out


def run() -> list[tuple[str, str, str]]:
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for label, path in cases(root / "models", root / "MARKER"):
            marker = root / "MARKER"
            env = {**os.environ, "HF_HOME": str(root / "hf"), "HF_HUB_OFFLINE": "1"}
            env["SAATT_MJ_CACHE"] = str(root / "cache")
            proc = subprocess.run(
                [sys.executable, "-c", CHILD, str(path)],
                input="y\ny\ny\n",
                capture_output=True,
                text=True,
                timeout=300,
                env=env,
            )
            line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT")), "")
            outcome = line.split()[1] if line else f"exit{proc.returncode}"
            if marker.exists():
                outcome = "code_ran"
                marker.unlink()
            results.append((label, outcome, line[7:][:140] or proc.stderr[-140:]))
    return results


def main() -> None:
    results = run()
    for label, outcome, detail in results:
        print(f"{label:22s} {outcome:10s} {detail!r}")
    n = {o: sum(1 for _, x, _ in results if x == o) for o in ("clean", "code_ran", "traceback")}
    print(
        f"model directories: tried {len(results)}, clean {n['clean']}, code ran "
        f"{n['code_ran']}, tracebacks {n['traceback']}, other {len(results) - sum(n.values())}"
    )


if __name__ == "__main__":
    main()
