"""Run the suite on one backend through the eval runner, or reuse a finished run.

``DIR/<backend>/`` is an ordinary run directory of :func:`saatt_mj.eval.runner.run_suite`.
A run there is reused when its ``run.json`` has the same config hash and status
``complete``; one with the same hash but unfinished is resumed; a different hash is an
error (the user chooses another ``--out``). The runner's hash does not cover the
calibration file read by ``2d-calibrated``, so that run directory also holds
``fidelity_calibration.toml`` (the response it ran with); a different response makes
the run stale and it is redone.
"""

from __future__ import annotations

import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from saatt_mj.errors import ConfigError
from saatt_mj.eval.store import RunStore
from saatt_mj.eval.suite import RunConfig, load_suite, resolve
from saatt_mj.fidelity.calibration import load_or_none, same_response

CALIB_COPY = "fidelity_calibration.toml"
CODE_STAMP = "fidelity_code.json"
# What decides an episode's result besides the run config: the worlds, the methods, the
# metrics and the episode loop (sources), and the MJCF models.
_CODE_GLOBS = (
    "world2d/**/*.py",
    "physics/**/*.py",
    "nav/**/*.py",
    "hypotheses/**/*.py",
    "scenarios/**/*.py",
    "metrics/**/*.py",
    "worlds.py",
    "params.py",
    "types.py",
    "episode.py",
)


def code_fingerprint() -> str:
    """sha256 (16 hex) over the sources and MJCF files that shape episode results."""
    import hashlib

    from saatt_mj.paths import assets_dir

    pkg = Path(__file__).resolve().parents[1]
    files = sorted({f for g in _CODE_GLOBS for f in pkg.glob(g) if f.is_file()})
    try:
        files += sorted((assets_dir() / "mjcf").rglob("*.xml"))
    except Exception:
        pass
    h = hashlib.sha256()
    for f in files:
        h.update(str(f.name).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _stamp(path: Path) -> str | None:
    import json

    try:
        return json.loads((path / CODE_STAMP).read_text()).get("code")
    except (OSError, ValueError):
        return None


def _write_stamp(path: Path, code: str) -> None:
    from saatt_mj.eval.store import write_json

    write_json(
        path / CODE_STAMP, {"code": code, "what": list(_CODE_GLOBS) + ["assets/mjcf/**/*.xml"]}
    )


@dataclass
class BackendRun:
    backend: str
    path: Path
    cfg: RunConfig
    reused: bool
    rows: list[dict[str, Any]]
    run_json: dict[str, Any] | None


def make_config(
    suite: str,
    backend: str,
    *,
    scenarios: Any = None,
    methods: Any = None,
    seeds: Any = None,
    hypotheses: str | None = None,
    llm: str | None = None,
    llm_dtype: str | None = None,
    params_file: str | None = None,
) -> RunConfig:
    """The suite resolved for ``backend`` (recordings off: fidelity does not need them)."""
    from saatt_mj import registry

    registry.world(backend)  # an unknown backend is a ConfigError naming the valid ones
    return resolve(
        load_suite(suite),
        backend=backend,
        scenarios=scenarios,
        methods=methods,
        seeds=seeds,
        hypotheses=hypotheses,
        llm=llm,
        llm_dtype=llm_dtype,
        params_file=params_file,
        record=False,
    )


def _calibration_now() -> Any:
    from saatt_mj import worlds

    return load_or_none(worlds.calibration_path())


def ensure_run(
    cfg: RunConfig,
    path: Path,
    *,
    workers: int | None = 1,
    progress: bool = False,
    log: Any = None,
    keep_stale: bool = False,
) -> BackendRun:
    """Reuse, resume or start the run of ``cfg`` in ``path``; returns its rows.

    A run made by other code (``fidelity_code.json``, see :func:`code_fingerprint`) is
    redone unless ``keep_stale``.
    """
    log = log or (lambda msg: print(msg, file=sys.stderr))
    path = Path(path)
    store = RunStore(path)
    old = store.read_run_json()
    code = code_fingerprint()
    if old is not None and not keep_stale and _stamp(path) != code:
        log(f"{path}: made by other code (sources or MJCF changed since); running it again")
        shutil.rmtree(path)
        old = None
    if cfg.backend == "2d-calibrated" and old is not None:
        resp = _calibration_now()
        used = load_or_none(path / CALIB_COPY)
        if resp is None or used is None or not same_response(resp, used):
            log(f"{path}: made with another calibration; running it again")
            shutil.rmtree(path)
            old = None
    if old is not None and old.get("config_hash") != cfg.config_hash():
        raise ConfigError(
            f"{path} holds a run of another configuration (hash {old.get('config_hash')} vs "
            f"{cfg.config_hash()}); choose another --out, or pass the flags it was made with"
        )
    reused = old is not None and old.get("status") == "complete"
    if not reused:
        if cfg.backend == "2d-calibrated":
            from saatt_mj import worlds

            path.mkdir(parents=True, exist_ok=True)
            if _calibration_now() is None:
                raise ConfigError(
                    f"backend 2d-calibrated needs {worlds.calibration_path()}; pass --calibrate"
                )
            shutil.copyfile(worlds.calibration_path(), path / CALIB_COPY)
        from saatt_mj.eval.runner import run_suite

        path.mkdir(parents=True, exist_ok=True)
        _write_stamp(path, code)
        n = len(cfg.episodes())
        log(f"running {n} episodes on {cfg.backend} in {path} ({'resume' if old else 'new'})")
        outcome = run_suite(cfg, path, workers=workers, resume=True, progress=progress)
        log(
            f"{cfg.backend}: {outcome.done}/{outcome.total} episodes ({outcome.ran} run now, "
            f"{outcome.wall_s:.1f} s)"
        )
        if outcome.interrupted:
            raise KeyboardInterrupt
    else:
        log(f"reusing the finished {cfg.backend} run in {path}")
    store = RunStore(path)
    return BackendRun(cfg.backend, path, cfg, reused, store.read_rows(), store.read_run_json())


def check_existing(path: Path, cfg: RunConfig) -> BackendRun:
    """An existing run directory given with --reuse: must match ``cfg`` and be complete."""
    store = RunStore(Path(path))
    rj = store.read_run_json()
    if rj is None:
        raise ConfigError(f"--reuse {path}: no run.json there")
    if rj.get("config_hash") != cfg.config_hash():
        raise ConfigError(
            f"--reuse {path}: made with another configuration (hash {rj.get('config_hash')} vs "
            f"{cfg.config_hash()}); pass the same "
            "--suite/--scenarios/--methods/--seeds/--hypotheses"
        )
    return BackendRun(cfg.backend, Path(path), cfg, True, store.read_rows(), rj)
