"""The client's enums print as names but stay the proto's numbers."""

from __future__ import annotations

import datetime

import pytest

import tig_client
from tig_client import EventKind, FlightEvent, FlightState, NoPath, NoPathCode, PlanStatus, ReplanKind
from tig_client import types as t

ENUMS = [v for v in vars(t).values() if isinstance(v, type) and issubclass(v, t._NamedEnum) and v is not t._NamedEnum]


def test_every_public_enum_prints_as_names():
    assert len(ENUMS) == 8, ENUMS
    for cls in ENUMS:
        assert getattr(tig_client, cls.__name__) is cls
        for member in cls:
            assert str(member) == member.name
            assert f"{member}" == member.name
            assert repr(member) == f"{cls.__name__}.{member.name}"
            assert eval(repr(member), {cls.__name__: cls}) is member


def test_they_stay_numbers():
    assert PlanStatus.OK == 1 and int(NoPathCode.INFEASIBLE) == 9
    assert f"{PlanStatus.NO_PATH:d}" == "2" and f"{EventKind.RESYNC:03x}" == "006"
    assert f"{PlanStatus.OK:>4}|{PlanStatus.OK:<4}|" == "  OK|OK  |"
    assert PlanStatus(2) is PlanStatus.NO_PATH and {PlanStatus.OK: "x"}[1] == "x"
    with pytest.raises(ValueError):
        PlanStatus(99)


def test_dataclasses_show_enum_fields_by_name():
    event = FlightEvent(EventKind.REPLANNED, "f-1", "m", 3, 2, FlightState.ACTIVE, ReplanKind.SPLICE)
    text = repr(event)
    assert "kind=EventKind.REPLANNED" in text
    assert "state=FlightState.ACTIVE" in text and "replan_kind=ReplanKind.SPLICE" in text
    assert "<" not in text.split("replan_time")[0]
    assert "code=NoPathCode.SEPARATED" in str(NoPath(NoPathCode.SEPARATED, "walled in"))
    assert repr(datetime.timedelta()) in text
