"""python -m saatt_mj.scenarios: the JSON Schema matches the validator; preview draws (17.11)."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import jsonschema
import pytest

from saatt_mj.errors import SaattError
from saatt_mj.paths import tasks_dir
from saatt_mj.scenarios import spec as S
from saatt_mj.scenarios.__main__ import main
from saatt_mj.scenarios.schema import scenario_schema, schema_json

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted(tasks_dir().glob("*.toml"))


@pytest.fixture(scope="module")
def validator():
    schema = scenario_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def test_shipped_schema_file_is_current():
    assert (ROOT / "docs" / "scenario.schema.json").read_text() == schema_json()


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_scenario_fits_the_schema(validator, path):
    errors = list(validator.iter_errors(tomllib.loads(path.read_text())))
    assert not errors, [e.message for e in errors]


def test_schema_covers_every_key_and_kind():
    schema = scenario_schema()
    assert set(schema["properties"]) == S._TOP_KEYS
    kinds = {k["title"]: k for k in schema["properties"]["pedestrians"]["items"]["oneOf"]}
    assert set(kinds) == set(S._PED_KEYS)
    for kind, keys in S._PED_KEYS.items():
        assert set(kinds[kind]["properties"]) == keys, kind
    radius = kinds["standing"]["properties"]["radius_m"]["oneOf"][0]
    assert (radius["minimum"], radius["maximum"]) == S.ped_field_limits(1.0)["radius_m"]


BASE = tomllib.loads((tasks_dir() / "C.toml").read_text())


def _bad(mutate):
    raw = copy.deepcopy(BASE)
    mutate(raw)
    return raw


BAD = {
    "unknown top key": lambda r: r.update(colour="red"),
    "unknown kind": lambda r: r["pedestrians"][0].update(kind="dancer"),
    "key of another kind": lambda r: r["pedestrians"][0].update(waypoints=[[1, 1]]),
    "radius too large": lambda r: r["pedestrians"][0].update(radius_m=5.0),
    "unknown behaviour": lambda r: r["pedestrians"][0].update(behaviour="dance"),
    "crossing without speed": lambda r: r["pedestrians"][0].pop("speed_mps"),
    "range of three": lambda r: r["pedestrians"][0].update(along=[0.1, 0.2, 0.3]),
    "side": lambda r: r["pedestrians"][0].update(side="up"),
    "room too small": lambda r: r["room"].update(width_m=0.5),
    "bad name": lambda r: r.update(name="../evil"),
    "no goal": lambda r: r.pop("goal"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_schema_and_validator_refuse_the_same_mistakes(validator, case):
    raw = _bad(BAD[case])
    assert list(validator.iter_errors(raw)), case
    with pytest.raises(SaattError):  # ScenarioError, or ConfigError for the name
        S._validate(raw, "bad.toml")


def test_preview_writes_an_image(tmp_path, capsys):
    out = tmp_path / "B.png"
    assert main(["preview", str(tasks_dir() / "B.toml"), "--seeds", "0-5", "--out", str(out)]) == 0
    from PIL import Image

    img = Image.open(out)
    assert img.size[0] > 1000 and img.size[1] > 800  # six panels at 7.16 in, 200 dpi
    assert "6 layout(s) of B" in capsys.readouterr().err
    assert main(["preview", "D_crowd", "--seeds", "3", "--out", str(tmp_path / "d.pdf")]) == 0
    assert (tmp_path / "d.pdf").read_bytes()[:4] == b"%PDF"


def test_cli_errors_are_one_line_with_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "X"\n[room]\nwidth_m = 10\nheight_m = 10\n[start]\nx = 1\ny = 1\n')
    assert main(["preview", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "goal" in err and "\n" not in err
    assert main(["preview", "B", "--seeds", "0-99"]) == 2
    assert main(["preview", "B", "--out", str(tmp_path / "x.txt")]) == 2
    assert main(["check", "B", "C"]) == 0
    assert main(["schema", "--out", str(tmp_path / "s.json")]) == 0
    assert (tmp_path / "s.json").read_text() == schema_json()
