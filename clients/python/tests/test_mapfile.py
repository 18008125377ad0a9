"""MapSpec.from_file / from_json: the CLI's map file format, without a server (but one test)."""

from __future__ import annotations

import copy
import json
import math
import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest

from tig_client import Bounds, ClearanceModel, MapFormatError, MapSpec, Obstacle

EXAMPLES = sorted((Path(__file__).resolve().parents[3] / "examples" / "maps").glob("*.json"))

SMALL = {
    "bounds": [0, 0, 100, 50],
    "safety_margin": 2,
    "obstacles": [
        {"id": 7, "x": 10, "y": 20, "a": 3, "b": 1.5, "theta": 0.25},
        {"id": "7", "x": 50, "y": 20, "a": 1, "b": 1, "theta": 0},
    ],
}


def test_there_are_example_maps():
    assert len(EXAMPLES) >= 10, EXAMPLES


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_every_example_map_reads_as_the_file_says(path: Path):
    raw = json.loads(path.read_text())
    spec = MapSpec.from_file(path)
    assert spec.name == raw["name"]
    assert spec.bounds == Bounds(*raw["bounds"])
    assert spec.safety_margin == raw["safety_margin"]
    assert spec.clearance == ClearanceModel[raw.get("clearance", "offset").upper()]
    assert spec.obstacles == tuple(
        Obstacle(o["id"], o["x"], o["y"], o["a"], o["b"], o["theta"]) for o in raw["obstacles"]
    )
    assert all(type(o.id) is type(r["id"]) for o, r in zip(spec.obstacles, raw["obstacles"]))
    # The same document as a dict reads the same (str paths work too).
    assert MapSpec.from_json(raw) == spec == MapSpec.from_file(str(path))


def test_defaults_and_ignored_fields_are_the_clis():
    extra = {"family": "x", "seed": 1, "expect": {"ok": True}, "start": [1, 1], "goal": "?"}
    spec = MapSpec.from_json({**SMALL, **extra})
    obstacles = (Obstacle(7, 10, 20, 3, 1.5, 0.25), Obstacle("7", 50, 20, 1, 1, 0))
    assert spec == MapSpec(Bounds(0, 0, 100, 50), 2.0, obstacles, "", ClearanceModel.OFFSET)
    assert isinstance(spec.bounds.xmin, float) and isinstance(spec.obstacles[0].x, float)
    assert MapSpec.from_json({**SMALL, "clearance": "eq1", "name": "yard"}).clearance == ClearanceModel.EQ1
    assert MapSpec.from_json({**SMALL, "obstacles": []}).obstacles == ()


def _obst(**over: object) -> dict:
    return {**SMALL, "obstacles": [{**SMALL["obstacles"][0], **over}]}


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ([1, 2], "a map is a JSON object, got an array"),
        ({k: v for k, v in SMALL.items() if k != "bounds"}, "bounds is missing"),
        ({k: v for k, v in SMALL.items() if k != "safety_margin"}, "safety_margin is missing"),
        ({k: v for k, v in SMALL.items() if k != "obstacles"}, "obstacles is missing"),
        ({**SMALL, "bounds": [0, 0, 1]}, "bounds must be [xmin, ymin, xmax, ymax], got 3 values"),
        ({**SMALL, "bounds": "0 0 1 1"}, "bounds must be [xmin, ymin, xmax, ymax], got a string"),
        ({**SMALL, "bounds": [0, 0, "1", 1]}, "bounds.xmax must be a number, got a string"),
        ({**SMALL, "bounds": [0, float("nan"), 1, 1]}, "bounds.ymin is not a finite number"),
        ({**SMALL, "bounds": [0, 0, 10**400, 1]}, "bounds.xmax is not a finite number"),
        ({**SMALL, "safety_margin": True}, "safety_margin must be a number, got a boolean"),
        ({**SMALL, "safety_margin": None}, "safety_margin must be a number, got null"),
        ({**SMALL, "safety_margin": float("inf")}, "safety_margin is not a finite number"),
        ({**SMALL, "name": 5}, "name must be a string, got a number"),
        ({**SMALL, "clearance": "Offset"}, "clearance must be \"offset\" or \"eq1\", got 'Offset'"),
        ({**SMALL, "clearance": 1}, "clearance must be \"offset\" or \"eq1\", got a number"),
        ({**SMALL, "obstacles": {"id": 1}}, "obstacles must be an array, got an object"),
        ({**SMALL, "obstacles": [SMALL["obstacles"][0], 3]}, "obstacles[1] must be an object, got a number"),
        (_obst(id=1.0), "obstacles[0].id must be an integer or a string, got a number"),
        (_obst(id=False), "obstacles[0].id must be an integer or a string, got a boolean"),
        (_obst(id=2**63), "obstacles[0].id 9223372036854775808 does not fit in 64 bits"),
        (_obst(a="3"), "obstacles[0] (id 7).a must be a number, got a string"),
        (_obst(theta=math.nan), "obstacles[0] (id 7).theta is not a finite number"),
        (
            {**SMALL, "obstacles": [{"id": "w", "x": 1, "y": 1, "a": 1, "b": 1}]},
            "obstacles[0] (id 'w').theta is missing",
        ),
        ({**SMALL, "obstacles": [{"x": 1}]}, "obstacles[0].id is missing"),
    ],
)
def test_errors_name_the_field(doc: object, message: str):
    with pytest.raises(MapFormatError) as err:
        MapSpec.from_json(doc)  # type: ignore[arg-type]
    assert str(err.value) == message
    assert isinstance(err.value, ValueError)


def test_file_errors_name_the_file(tmp_path: Path):
    bad = tmp_path / "bad.json"
    bad.write_text('{"bounds": [0, 0, 1')
    with pytest.raises(MapFormatError, match=r"bad\.json: malformed map file: "):
        MapSpec.from_file(bad)
    # Python's json reads NaN; JSON, and so the CLI, does not.
    bad.write_text(json.dumps({**SMALL, "safety_margin": float("nan")}))
    with pytest.raises(MapFormatError, match=r"bad\.json: malformed map file: NaN is not a JSON number"):
        MapSpec.from_file(bad)
    bad.write_bytes(b'{"name": "\xff"}')
    with pytest.raises(MapFormatError, match=r"bad\.json: malformed map file"):
        MapSpec.from_file(bad)
    bad.write_text(json.dumps({**SMALL, "bounds": [0, 0]}))
    with pytest.raises(MapFormatError, match=r"^.*bad\.json: bounds must be"):
        MapSpec.from_file(bad)
    bad.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(MapFormatError, match=r"bad\.json: malformed map file"):
        MapSpec.from_file(bad)
    with pytest.raises(FileNotFoundError):
        MapSpec.from_file(tmp_path / "missing.json")


QUERY = {"start": [1, 1], "goal": [99, 99]}


def _set(key: str, value: object) -> Callable[[dict], None]:
    return lambda d: d.update({key: value})


def _set_obstacle(key: str, value: object) -> Callable[[dict], None]:
    return lambda d: d["obstacles"][0].update({key: value})


# Shape changes only: with the ranges all valid, the CLI accepts a map iff the reader does.
VARIANTS: dict[str, Callable[[dict], None]] = {
    "as is": lambda d: None,
    "no name": lambda d: d.pop("name"),
    "eq1": _set("clearance", "eq1"),
    "unknown fields": _set("family", "x"),
    "unknown obstacle field": _set_obstacle("colour", "red"),
    "negative id": _set_obstacle("id", -5),
    "string id": _set_obstacle("id", "tower"),
    "integer numbers": _set("bounds", [0, 0, 100, 100]),
    "no theta": lambda d: d["obstacles"][0].pop("theta"),
    "no safety_margin": lambda d: d.pop("safety_margin"),
    "clearance Offset": _set("clearance", "Offset"),
    "clearance null": _set("clearance", None),
    "float id": _set_obstacle("id", 1.0),
    "bool id": _set_obstacle("id", True),
    "bool margin": _set("safety_margin", True),
    "3 bounds": _set("bounds", [0, 0, 100]),
    "name number": _set("name", 3),
    "name null": _set("name", None),
    "x string": _set_obstacle("x", "5"),
    "obstacles null": _set("obstacles", None),
}


@pytest.mark.parametrize("variant", VARIANTS, ids=str)
def test_the_cli_and_the_reader_accept_the_same_shapes(variant: str, tig_binary: Path, tmp_path: Path):
    doc = {
        "name": "p",
        "bounds": [0.0, 0.0, 100.0, 100.0],
        "safety_margin": 1.0,
        "obstacles": [{"id": 1, "x": 50.0, "y": 50.0, "a": 5.0, "b": 3.0, "theta": 0.1}],
        **QUERY,
    }
    doc = copy.deepcopy(doc)
    VARIANTS[variant](doc)
    path = tmp_path / "m.json"
    path.write_text(json.dumps(doc))
    cli = subprocess.run([str(tig_binary), "plan", str(path), "--json"], capture_output=True, text=True, timeout=60)
    assert cli.returncode in (0, 1), cli
    try:
        MapSpec.from_file(path)
        reader_ok = True
    except MapFormatError:
        reader_ok = False
    assert reader_ok == (cli.returncode == 0), (cli.stdout, cli.stderr)


def test_the_server_stores_an_example_map_as_read(client, unique_id):
    spec = MapSpec.from_file(EXAMPLES[0])
    created = client.create_map(spec, map_id=unique_id())
    assert created.spec == spec
    assert client.get_map(created.map_id).spec == spec
