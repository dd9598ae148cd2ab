"""The asyncio client `sph_cosim.aio` against a real server: the same surface, the same results as
the blocking client bit for bit, errors as the same typed exceptions, many sessions from one loop."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from sph_cosim import Client, InvalidArgument, NotFound, StepDiscarded
from sph_cosim.aio import AsyncClient, AsyncSession

from conftest import TINY


def test_the_async_client_gives_the_blocking_clients_results(server) -> None:
    async def run():
        async with AsyncClient(server.address, timeout=60) as c:
            assert await c.health() == "SERVING"
            assert "taylor_green" in [s.name for s in await c.list_scenes()]
            async with await c.init(scene="taylor_green", overrides=TINY) as s:
                assert isinstance(s, AsyncSession)
                h = s.suggested_step
                saved = await s.save()
                first = await s.step(h, inputs={"force_x": 1.0})
                await s.set({"nu": 0.02})
                assert (await s.get(["nu"]))["nu"] == 0.02
                await s.set({"nu": 0.01})
                fields = await s.fields(["x", "u"])
                png = await s.render_png(200)
                blob = await s.export_state()
                assert await s.restore(saved) == 0.0
                again = await s.step(h, inputs={"force_x": 1.0})
                assert again.outputs == first.outputs
                assert await s.free_state(saved) == 0
                with pytest.raises(InvalidArgument):
                    await s.step(-1.0)
                with pytest.raises(NotFound):
                    await s.restore("state-99")
                await s.set({"c0": 0.5})
                with pytest.raises(StepDiscarded):
                    await s.step(h, inputs={"force_x": 2.0})
                await s.set({"c0": 10.0})
                moved = await c.import_state(blob)
                many = await c.step_many([(moved, h, None), (s, h, None)])
                await moved.close()
                return first, fields, png, blob, [m.outputs for m in many]

    first, fields, png, blob, many = asyncio.run(run())
    with Client(server.address, timeout=60) as c, c.init(scene="taylor_green", overrides=TINY) as s:
        h = s.suggested_step
        assert s.step(h, inputs={"force_x": 1.0}).outputs == first.outputs
        f = s.fields(["x", "u"])
        assert all(np.array_equal(f[k], fields[k]) for k in ("x", "u"))
        assert s.export_state() == blob
        assert many[0] == many[1] == s.step(h).outputs
    assert png.startswith(b"\x89PNG")


def test_many_sessions_step_concurrently_from_one_event_loop(server) -> None:
    async def run():
        async with AsyncClient(server.address, timeout=60) as c:
            sessions = await asyncio.gather(*(c.init(scene="taylor_green", overrides=TINY) for _ in range(4)))
            h = sessions[0].suggested_step
            results = await asyncio.gather(*(s.step(h, inputs={"force_x": float(k)}) for k, s in enumerate(sessions)))
            await asyncio.gather(*(s.close() for s in sessions))
            return [r.outputs["kinetic_energy"] for r in results]

    energies = asyncio.run(run())
    assert len(set(energies)) == 4, "each session got its own input"
