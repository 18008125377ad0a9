"""The asyncio client's docstrings are its sync twin's (shared by aio._docs_from), not a copy."""

from __future__ import annotations

import inspect

import pytest

from tig_client import (
    AsyncEventStream,
    AsyncPlannerClient,
    AsyncResumingEventStream,
    EventStream,
    PlannerClient,
    ResumingEventStream,
)
from tig_client import aio

TWINS = [
    (PlannerClient, AsyncPlannerClient),
    (EventStream, AsyncEventStream),
    (ResumingEventStream, AsyncResumingEventStream),
]


def _public(cls: type) -> dict[str, object]:
    return {n: m for n, m in vars(cls).items() if not n.startswith("_") and (callable(m) or isinstance(m, property))}


@pytest.mark.parametrize(("sync_cls", "async_cls"), TWINS, ids=lambda c: c.__name__)
def test_every_public_async_member_has_its_sync_twins_docstring(sync_cls: type, async_cls: type):
    members = _public(async_cls)
    assert members, async_cls
    for name, member in members.items():
        twin = getattr(sync_cls, name, None)
        assert twin is not None, f"{async_cls.__name__}.{name} has no sync twin"
        assert twin.__doc__, f"{sync_cls.__name__}.{name} has no docstring"
        assert member.__doc__ == aio.async_doc(twin.__doc__), name
        assert inspect.getdoc(getattr(async_cls, name)) == inspect.cleandoc(member.__doc__)


def test_every_public_sync_method_has_an_async_twin():
    for sync_cls, async_cls in TWINS:
        assert set(_public(sync_cls)) == set(_public(async_cls)), sync_cls


def test_the_async_wording_names_the_async_classes():
    assert ":class:`AsyncResumingEventStream`" in (AsyncPlannerClient.watch_flight.__doc__ or "")
    assert "a pending ``async for`` ends" in (AsyncEventStream.cancel.__doc__ or "")
    assert AsyncPlannerClient.list_maps.__doc__ == PlannerClient.list_maps.__doc__
    assert aio.async_doc(None) is None


def test_an_async_twin_with_its_own_docstring_is_refused():
    class Sync:
        def go(self) -> None:
            """Goes."""

    class Async:
        async def go(self) -> None:
            """Goes, kept by hand."""

    with pytest.raises(TypeError, match=r"Async\.go has a docstring; it takes Sync's"):
        aio._docs_from(Sync)(Async)
