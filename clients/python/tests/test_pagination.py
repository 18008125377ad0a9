"""ListMaps and ListFlights a page at a time, and the helpers that walk every page."""

from __future__ import annotations

import pytest
from conftest import corridor_map

from tig_client import AsyncPlannerClient, InvalidArgument, MapSpec, PlannerClient


def _fleet(client: PlannerClient) -> tuple[list[str], list[str]]:
    """Five maps, created out of id order, and five flights on the second map."""
    map_ids = ["m5", "m1", "m4", "m2", "m3"]
    for map_id in map_ids:
        client.create_map(MapSpec(bounds=corridor_map().bounds), map_id=map_id)
    flight_ids = ["f3", "f1", "f5", "f2", "f4"]
    for i, flight_id in enumerate(flight_ids):
        y = 10 + 20 * i
        client.start_flight("m1", (5, y), (195, y), flight_id=flight_id)
    return map_ids, sorted(flight_ids)


def test_pages_walk_maps_in_creation_order_and_flights_by_id(server_factory):
    srv = server_factory()
    with PlannerClient(srv.address, timeout_s=10) as client:
        map_ids, flight_ids = _fleet(client)
        pages, token = [], ""
        while True:
            page = client.list_maps_page(page_size=2, page_token=token)
            pages.append([m.map_id for m in page.items])
            if not page.next_page_token:
                break
            token = page.next_page_token
        assert pages == [["m5", "m1"], ["m4", "m2"], ["m3"]]
        assert [m.map_id for m in client.list_maps(page_size=2)] == map_ids
        assert [m.map_id for m in client.list_maps()] == map_ids

        first = client.list_flights_page("m1", page_size=3)
        assert [f.flight_id for f in first.items] == flight_ids[:3] and first.next_page_token
        rest = client.list_flights_page("m1", page_size=3, page_token=first.next_page_token)
        assert [f.flight_id for f in rest.items] == flight_ids[3:] and rest.next_page_token == ""
        assert [f.flight_id for f in client.list_flights("m1", page_size=1)] == flight_ids
        assert client.list_flights("m2") == []

        with pytest.raises(InvalidArgument) as info:
            client.list_maps_page(page_size=-1)
        assert info.value.message.startswith("page_size:")
        with pytest.raises(InvalidArgument) as info:
            client.list_maps_page(page_token="garbage")
        assert info.value.message.startswith("page_token:")
        with pytest.raises(InvalidArgument) as info:
            client.list_flights_page("m2", page_token=first.next_page_token)
        assert info.value.message.startswith("page_token: was issued for another request")


@pytest.mark.asyncio
async def test_async_pages(server_factory):
    srv = server_factory()
    with PlannerClient(srv.address, timeout_s=10) as sync_client:
        map_ids, flight_ids = _fleet(sync_client)
    async with AsyncPlannerClient(srv.address, timeout_s=10) as client:
        page = await client.list_maps_page(page_size=4)
        assert [m.map_id for m in page.items] == map_ids[:4] and page.next_page_token
        assert [m.map_id for m in await client.list_maps(page_size=2)] == map_ids
        assert [f.flight_id for f in await client.list_flights(page_size=2)] == flight_ids
        with pytest.raises(InvalidArgument):
            await client.list_flights_page(page_size=-3)
