"""Reading the CLI's map file format (``tig plan map.json``) into a :class:`MapSpec`.

The format is the one ``crates/tig-core/src/map.rs`` defines and other tools read::

    {"name", "bounds": [xmin, ymin, xmax, ymax], "safety_margin", "clearance",
     "start": [x, y], "goal": [x, y],
     "obstacles": [{"id": int|str, "x", "y", "a", "b", "theta"}]}

with the CLI's defaults: ``name`` "" and ``clearance`` "offset" when absent; every other map
field is required. ``start`` and ``goal`` (a query, not part of a map) and unknown fields
(``family``, ``seed``, ``expect``, ...) are ignored, as the CLI ignores unknown fields.

Only the shape is checked here (field present, of the right JSON type, numbers finite), each
error naming the field; the ranges (bounds not empty, semi-axes > 0, ids unique, ...) are the
server's to check, in one place for the CLI, the file format and the service, and
:meth:`PlannerClient.create_map` reports them as :class:`InvalidArgument`.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from typing import Any, Union

from .types import Bounds, ClearanceModel, MapSpec, Obstacle, ObstacleId

PathLike = Union[str, "os.PathLike[str]"]

_CLEARANCE = {"offset": ClearanceModel.OFFSET, "eq1": ClearanceModel.EQ1}
# The core reads integer ids as i64.
_I64 = (-(2**63), 2**63 - 1)


class MapFormatError(ValueError):
    """A map document that is not of the CLI's map file format; the message names the field."""


def _type_name(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, (list, tuple)):
        return "an array"
    if isinstance(value, Mapping):
        return "an object"
    return type(value).__name__


def _number(value: Any, field: str) -> float:
    # bool is an int in Python but not a number in JSON.
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MapFormatError(f"{field} must be a number, got {_type_name(value)}")
    try:
        out = float(value)
    except OverflowError:
        raise MapFormatError(f"{field} is not a finite number") from None
    if not math.isfinite(out):
        raise MapFormatError(f"{field} is not a finite number")
    return out


def _required(doc: Mapping[str, Any], key: str, where: str) -> Any:
    if key not in doc:
        raise MapFormatError(f"{where}{key} is missing")
    return doc[key]


def _obstacle_id(value: Any, field: str) -> ObstacleId:
    if isinstance(value, str):
        return value
    if isinstance(value, int) and not isinstance(value, bool):
        if not _I64[0] <= value <= _I64[1]:
            raise MapFormatError(f"{field} {value} does not fit in 64 bits")
        return value
    raise MapFormatError(f"{field} must be an integer or a string, got {_type_name(value)}")


def _obstacle(value: Any, index: int) -> Obstacle:
    where = f"obstacles[{index}]"
    if not isinstance(value, Mapping):
        raise MapFormatError(f"{where} must be an object, got {_type_name(value)}")
    oid = _obstacle_id(_required(value, "id", f"{where}."), f"{where}.id")
    # Named by id too, as the server's messages name obstacles.
    named = f"{where} (id {oid!r})."
    x, y, a, b, theta = (_number(_required(value, k, named), named + k) for k in ("x", "y", "a", "b", "theta"))
    return Obstacle(oid, x, y, a, b, theta)


def map_spec_from_json(doc: Any) -> MapSpec:
    """The :class:`MapSpec` of a parsed map document (see the module docs)."""
    if not isinstance(doc, Mapping):
        raise MapFormatError(f"a map is a JSON object, got {_type_name(doc)}")
    name = doc.get("name", "")
    if not isinstance(name, str):
        raise MapFormatError(f"name must be a string, got {_type_name(name)}")
    bounds = _required(doc, "bounds", "")
    if not isinstance(bounds, (list, tuple)) or len(bounds) != 4:
        got = f"{len(bounds)} values" if isinstance(bounds, (list, tuple)) else _type_name(bounds)
        raise MapFormatError(f"bounds must be [xmin, ymin, xmax, ymax], got {got}")
    xmin, ymin, xmax, ymax = (
        _number(v, f"bounds.{k}") for v, k in zip(bounds, ("xmin", "ymin", "xmax", "ymax"))
    )
    margin = _number(_required(doc, "safety_margin", ""), "safety_margin")
    clearance_name = doc.get("clearance", "offset")
    if not isinstance(clearance_name, str) or clearance_name not in _CLEARANCE:
        shown = repr(clearance_name) if isinstance(clearance_name, str) else _type_name(clearance_name)
        raise MapFormatError(f"clearance must be \"offset\" or \"eq1\", got {shown[:70]}")
    obstacles = _required(doc, "obstacles", "")
    if not isinstance(obstacles, (list, tuple)):
        raise MapFormatError(f"obstacles must be an array, got {_type_name(obstacles)}")
    return MapSpec(
        bounds=Bounds(xmin, ymin, xmax, ymax),
        safety_margin=margin,
        obstacles=tuple(_obstacle(o, i) for i, o in enumerate(obstacles)),
        name=name,
        clearance=_CLEARANCE[clearance_name],
    )


def _no_constants(token: str) -> float:
    # Python's json reads NaN and Infinity; the format (JSON) has no such numbers.
    raise ValueError(f"{token} is not a JSON number")


def map_spec_from_file(path: PathLike) -> MapSpec:
    """The :class:`MapSpec` of a map file; errors start with the file's name."""
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f, parse_constant=_no_constants)
    except (ValueError, UnicodeDecodeError) as e:
        raise MapFormatError(f"{os.fspath(path)}: malformed map file: {e}") from e
    except RecursionError:
        raise MapFormatError(f"{os.fspath(path)}: malformed map file: nested too deeply") from None
    try:
        return map_spec_from_json(doc)
    except MapFormatError as e:
        raise MapFormatError(f"{os.fspath(path)}: {e}") from None
