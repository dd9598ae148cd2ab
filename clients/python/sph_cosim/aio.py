"""The asyncio client, on ``grpc.aio``: the surface of :mod:`sph_cosim.client` with every call a
coroutine, for controllers that drive many sessions (or servers) from one event loop::

    import asyncio
    from sph_cosim.aio import AsyncClient

    async def main():
        async with AsyncClient("127.0.0.1:50051") as client:
            async with await client.init(scene="taylor_green") as s:
                r = await s.step(s.suggested_step, inputs={"force_x": 0.5})
                print(r.time, r.outputs["kinetic_energy"])

    asyncio.run(main())

Each call is the same operation as the blocking client's (the requests, replies, errors and
results are built by the same code), driven with ``await``.
"""

from __future__ import annotations

from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, TypeVar

import grpc
import grpc.aio
import numpy as np

from .client import (
    BodyForces,
    Operation,
    SceneInfo,
    StepResult,
    _ClientOperations,
    _SessionOperations,
)
from .errors import SphCosimError, StepDiscarded, StepFailed, from_rpc_error

T = TypeVar("T")

__all__ = ["AsyncClient", "AsyncSession"]


async def _drive(client: "AsyncClient", op: "Operation[T]") -> T:
    """Runs an operation with awaited calls."""
    try:
        call = next(op)
        while True:
            try:
                reply = await client._call(client._method(call[0]), call[1])
            except SphCosimError as e:
                call = op.throw(e)
            else:
                call = op.send(reply)
    except StopIteration as done:
        return done.value


class AsyncClient(_ClientOperations):
    """An asyncio connection to one sph-cosim server (arguments as :class:`sph_cosim.Client`)."""

    def __init__(
        self,
        address: str,
        token: Optional[str] = None,
        timeout: Optional[float] = None,
        tls: bool = False,
        root_certificates: Optional[bytes] = None,
    ) -> None:
        self._connect(grpc.aio, AsyncSession, address, token, timeout, tls, root_certificates)

    async def _call(self, method: Callable[..., Any], request: Any) -> Any:
        try:
            return await method(request, metadata=self._metadata, timeout=self.timeout)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None

    async def list_scenes(self) -> List[SceneInfo]:
        """The built-in scenes, sorted by name."""
        return await _drive(self, self._list_scenes())

    async def init(
        self,
        scene: Optional[str] = None,
        scene_toml: Optional[str] = None,
        parameters: Optional[Mapping[str, float]] = None,
        overrides: Optional[Sequence[str]] = None,
    ) -> "AsyncSession":
        """A new session (as :meth:`sph_cosim.Client.init`)."""
        return await _drive(self, self._init(scene, scene_toml, parameters, overrides))

    async def step_many(
        self, steps: Sequence[Tuple["AsyncSession", float, Optional[Mapping[str, float]]]]
    ) -> List["StepResult | StepDiscarded | StepFailed | SphCosimError"]:
        """One ``StepMany`` call (as :meth:`sph_cosim.Client.step_many`)."""
        return await _drive(self, self._step_many(steps))

    async def import_state(self, state: bytes) -> "AsyncSession":
        """A new session from bytes made by ``export_state`` (on any server)."""
        return await _drive(self, self._import_state(state))

    async def health(self, service: str = "") -> str:
        """The grpc.health.v1 status of the server, or of one service."""
        return await _drive(self, self._health(service))

    async def close(self) -> None:
        """Closes the channel (sessions stay on the server until terminated or expired)."""
        await self._channel.close()

    async def __aenter__(self) -> "AsyncClient":
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()


class AsyncSession(_SessionOperations):
    """One simulation on the server (as :class:`sph_cosim.Session`, every call a coroutine). Use as
    ``async with`` to terminate it on exit."""

    client: AsyncClient

    async def step(self, step_size: float, inputs: Optional[Mapping[str, float]] = None) -> StepResult:
        """Advances by ``step_size`` seconds; raises :class:`StepDiscarded` / :class:`StepFailed`."""
        return await _drive(self.client, self._step(step_size, inputs))

    async def forces(self, body: Optional[str] = None) -> List[BodyForces]:
        """Forces on every body (or one) at the session time."""
        return await _drive(self.client, self._forces(body))

    async def get(self, names: Optional[Sequence[str]] = None) -> Dict[str, float]:
        """Current values by name (all variables when ``names`` is None)."""
        return await _drive(self.client, self._get(names))

    async def set(self, values: Mapping[str, float]) -> None:
        """Writes inputs and tunable parameters by name, all or nothing."""
        await _drive(self.client, self._set(values))

    async def save(self) -> str:
        """Saves the state in server memory; returns its id."""
        return await _drive(self.client, self._save())

    async def restore(self, state_id: str) -> float:
        """Restores a saved state; returns (and adopts) its time."""
        return await _drive(self.client, self._restore(state_id))

    async def free_state(self, state_id: str) -> int:
        """Frees a saved state; returns how many the session still holds."""
        return await _drive(self.client, self._free_state(state_id))

    async def reset(self) -> float:
        """Back to the state Init made; returns the time."""
        return await _drive(self.client, self._reset())

    async def export_state(self) -> bytes:
        """The whole state as versioned bytes."""
        return await _drive(self.client, self._export_state())

    async def fields(self, names: Optional[Sequence[str]] = None, stride: int = 1) -> Dict[str, np.ndarray]:
        """Particle fields as numpy arrays (as :meth:`sph_cosim.Session.fields`)."""
        wanted, req = self._fields_request(names, stride)
        try:
            stream = self.client._stub.GetFields(req, metadata=self.client._metadata, timeout=self.client.timeout)
            chunks = [chunk async for chunk in stream]
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None
        return self._fields_arrays(wanted, chunks)

    async def render(self, width: int = 640, window: Optional[Tuple[float, float, float, float]] = None) -> np.ndarray:
        """The vorticity picture as an RGB array (as :meth:`sph_cosim.Session.render`)."""
        return self._rgb(await _drive(self.client, self._render(width, window, png=False)))

    async def render_png(self, width: int = 640, window: Optional[Tuple[float, float, float, float]] = None) -> bytes:
        """As :meth:`render`, encoded as PNG bytes by the server."""
        return (await _drive(self.client, self._render(width, window, png=True))).png

    async def close(self) -> None:
        """Terminates the session on the server (a session already gone is not an error here)."""
        await _drive(self.client, self._close())

    async def __aenter__(self) -> "AsyncSession":
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()
