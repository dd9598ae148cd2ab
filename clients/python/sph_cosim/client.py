"""The sph-cosim client: a :class:`Client` per server, a :class:`Session` per simulation.

A session is driven like an FMI co-simulation unit::

    with Client("127.0.0.1:50051") as client:
        with client.init(scene="taylor_green", parameters={"nu": 0.02}) as s:
            for _ in range(10):
                r = s.step(s.suggested_step, inputs={"force_x": 0.5})
                print(r.time, r.outputs["kinetic_energy"])

Values are addressed by name on this side; the client maps names to value references using the
model description the server sent at ``init``.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, Generator, Iterable, List, Mapping, Optional, Sequence, Tuple, TypeVar

import grpc
import numpy as np

from .errors import SphCosimError, StepDiscarded, StepFailed, from_code, from_rpc_error
from .v1 import cosim_pb2 as pb
from .v1 import cosim_pb2_grpc as pb_grpc

T = TypeVar("T")

#: Names of the particle fields :meth:`Session.fields` can ask for.
FIELD_NAMES: Tuple[str, ...] = ("x", "y", "u", "v", "pressure", "density", "kind", "level")

_CAUSALITY = {pb.PARAMETER: "parameter", pb.INPUT: "input", pb.OUTPUT: "output"}


@dataclass(frozen=True)
class SceneInfo:
    """A built-in scene."""

    name: str
    description: str


@dataclass(frozen=True)
class Variable:
    """One variable of a session's model description."""

    name: str
    value_reference: int
    causality: str  # "parameter", "input" or "output"
    unit: str
    start: float
    min: float
    max: float
    description: str


@dataclass(frozen=True)
class Vec2:
    x: float
    y: float


@dataclass(frozen=True)
class BodyForces:
    """Forces of the fluid on one body, and the body's rigid-body state (per unit depth, SI)."""

    name: str
    force: Vec2
    pressure_force: Vec2
    viscous_force: Vec2
    torque: float
    pressure_torque: float
    viscous_torque: float
    power: float
    position: Vec2
    angle: float
    velocity: Vec2
    angular_velocity: float


@dataclass(frozen=True)
class Diagnostics:
    """Health of the fluid after a step."""

    max_speed_over_c0: float
    max_density_deviation: float
    kinetic_energy: float
    max_speed: float
    time_step: float
    free_surface_particles: int
    guard: str


@dataclass(frozen=True)
class StepResult:
    """The result of a completed communication step."""

    time: float
    outputs: Dict[str, float]
    bodies: List[BodyForces]
    substeps: int
    wall_seconds: float
    diagnostics: Diagnostics


def _vec(v: Any) -> Vec2:
    return Vec2(v.x, v.y)


def _body(b: Any) -> BodyForces:
    return BodyForces(
        name=b.name,
        force=_vec(b.force),
        pressure_force=_vec(b.pressure_force),
        viscous_force=_vec(b.viscous_force),
        torque=b.torque,
        pressure_torque=b.pressure_torque,
        viscous_torque=b.viscous_torque,
        power=b.power,
        position=_vec(b.position),
        angle=b.angle,
        velocity=_vec(b.velocity),
        angular_velocity=b.angular_velocity,
    )


def _diagnostics(d: Any) -> Diagnostics:
    return Diagnostics(
        max_speed_over_c0=d.max_speed_over_c0,
        max_density_deviation=d.max_density_deviation,
        kinetic_energy=d.kinetic_energy,
        max_speed=d.max_speed,
        time_step=d.time_step,
        free_surface_particles=d.free_surface_particles,
        guard=d.guard,
    )


def _variables(model: Any) -> List[Variable]:
    return [
        Variable(
            name=v.name,
            value_reference=v.value_reference,
            causality=_CAUSALITY.get(v.causality, "unspecified"),
            unit=v.unit,
            start=v.start,
            min=v.min,
            max=v.max,
            description=v.description,
        )
        for v in model.variables
    ]


# grpc.health.v1 is two tiny messages: HealthCheckRequest{string service = 1} and
# HealthCheckResponse{ServingStatus status = 1}; encoding them here saves a dependency.
_HEALTH_STATUS = {0: "UNKNOWN", 1: "SERVING", 2: "NOT_SERVING", 3: "SERVICE_UNKNOWN"}


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        out.append(b | (0x80 if n else 0))
        if not n:
            return bytes(out)


def _encode_health_request(service: str) -> bytes:
    data = service.encode()
    return b"\x0a" + _varint(len(data)) + data if data else b""


def _decode_health_status(data: bytes) -> int:
    # Field 1, wire type 0 (tag byte 0x08), then a varint; absent means 0.
    i = 0
    while i < len(data):
        tag = data[i]
        i += 1
        value, shift = 0, 0
        while True:
            b = data[i]
            i += 1
            value |= (b & 0x7F) << shift
            shift += 7
            if not b & 0x80:
                break
        if tag == 0x08:
            return value
    return 0


#: What an operation yields to its driver: the name of a stub method (or of a client attribute such
#: as ``_health_check``) and the request; the driver sends back the reply, or throws the typed error.
Call = Tuple[str, Any]
Operation = Generator[Call, Any, T]


def _drive(client: "Client", op: "Operation[T]") -> T:
    """Runs an operation with blocking calls."""
    try:
        call = next(op)
        while True:
            try:
                reply = client._call(client._method(call[0]), call[1])
            except SphCosimError as e:
                call = op.throw(e)
            else:
                call = op.send(reply)
    except StopIteration as done:
        return done.value


class _ClientOperations:
    """The calls of a client, written once as operations (generators) that the blocking
    :class:`Client` and the asyncio :class:`~sph_cosim.aio.AsyncClient` drive."""

    _stub: Any
    _session_class: Any

    def _connect(
        self,
        grpc_module: Any,
        session_class: Any,
        address: str,
        token: Optional[str],
        timeout: Optional[float],
        tls: bool,
        root_certificates: Optional[bytes],
    ) -> None:
        """The channel (of ``grpc`` or ``grpc.aio``), its stub and the health check."""
        self.address = address
        self.timeout = timeout
        self._metadata = _bearer(token)
        self._channel = _channel(grpc_module, address, token, tls, root_certificates)
        self._stub = pb_grpc.CoSimulationStub(self._channel)
        self._session_class = session_class
        # grpc.health.v1.Health/Check, encoded here (see _encode_health_request).
        self._health_check = self._channel.unary_unary(
            "/grpc.health.v1.Health/Check",
            request_serializer=_encode_health_request,
            response_deserializer=_decode_health_status,
        )

    def _method(self, name: str) -> Any:
        return getattr(self._stub, name) if hasattr(self._stub, name) else getattr(self, name)

    def _session(self, r: Any) -> Any:
        return self._session_class(self, r.session_id, _variables(r.model), r.time, r.suggested_step, list(r.passes), r.fluid_particles)

    def _list_scenes(self) -> "Operation[List[SceneInfo]]":
        r = yield ("ListScenes", pb.ListScenesRequest())
        return [SceneInfo(s.name, s.description) for s in r.scenes]

    def _init(
        self,
        scene: Optional[str],
        scene_toml: Optional[str],
        parameters: Optional[Mapping[str, float]],
        overrides: Optional[Sequence[str]],
    ) -> "Operation[Any]":
        req = pb.InitRequest(
            scene=scene or "",
            scene_toml=scene_toml or "",
            parameters=dict(parameters or {}),
            overrides=list(overrides or []),
        )
        r = yield ("Init", req)
        return self._session(r)

    def _step_many(self, steps: Sequence[Tuple[Any, float, Optional[Mapping[str, float]]]]) -> "Operation[List[Any]]":
        req = pb.StepManyRequest(steps=[s._step_request(h, inputs) for s, h, inputs in steps])
        r = yield ("StepMany", req)
        return [s._result(e.step) if e.code == 0 else from_code(e.code, e.error) for (s, _, _), e in zip(steps, r.results)]

    def _import_state(self, state: bytes) -> "Operation[Any]":
        r = yield ("ImportState", pb.ImportStateRequest(state=state))
        return self._session(r)

    def _health(self, service: str) -> "Operation[str]":
        status = yield ("_health_check", service)
        return _HEALTH_STATUS.get(status, f"UNKNOWN({status})")


def _step_groups(steps: Sequence[Any], groups: Mapping[Client, List[int]]) -> List[Any]:
    """One ``StepMany`` per client for the entries ``groups`` gives it, the calls in threads; a call
    that fails raises its error here."""
    out: List[Any] = [None] * len(steps)
    errors: List[BaseException] = []

    def run(client: Client, ks: List[int]) -> None:
        try:
            for k, r in zip(ks, client.step_many([steps[k] for k in ks])):
                out[k] = r
        except BaseException as e:  # noqa: BLE001  re-raised below, in the caller's thread
            errors.append(e)

    threads = [threading.Thread(target=run, args=(c, ks)) for c, ks in groups.items()]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise errors[0]
    return out


def _channel_options() -> List[Tuple[str, int]]:
    return [("grpc.max_receive_message_length", -1), ("grpc.max_send_message_length", -1)]


def _bearer(token: Optional[str]) -> Tuple[Tuple[str, str], ...]:
    return (("authorization", f"Bearer {token}"),) if token else ()


def _is_loopback(address: str) -> bool:
    import ipaddress

    host = address.rsplit(":", 1)[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _channel(grpc_module: Any, address: str, token: Optional[str], tls: bool, root_certificates: Optional[bytes]) -> Any:
    """A channel of ``grpc_module`` (``grpc`` or ``grpc.aio``): TLS when ``tls`` or
    ``root_certificates`` (PEM of the CAs to trust; the system's when None), else plaintext, with a
    warning when a token would travel in plaintext off loopback."""
    import warnings

    secure = tls or root_certificates is not None
    if token and not secure and not _is_loopback(address):
        warnings.warn(
            f"the bearer token travels in plaintext to {address}; connect with tls=True "
            "(and root_certificates=...) to a server started with --tls-cert/--tls-key",
            stacklevel=3,
        )
    if secure:
        credentials = grpc.ssl_channel_credentials(root_certificates=root_certificates)
        return grpc_module.secure_channel(address, credentials, options=_channel_options())
    return grpc_module.insecure_channel(address, options=_channel_options())


class Client(_ClientOperations):
    """A connection to one sph-cosim server.

    ``address`` is ``host:port``; ``token`` is sent as ``authorization: Bearer <token>`` on every call
    (for a server started with ``--token-file``); ``timeout`` (seconds) bounds each call. ``tls=True``
    or ``root_certificates`` (PEM bytes of the CAs to trust) connects with TLS to a server started
    with ``--tls-cert``/``--tls-key``; a token sent in plaintext off loopback gives a warning.
    """

    def __init__(
        self,
        address: str,
        token: Optional[str] = None,
        timeout: Optional[float] = None,
        tls: bool = False,
        root_certificates: Optional[bytes] = None,
    ) -> None:
        self._connect(grpc, Session, address, token, timeout, tls, root_certificates)

    def _call(self, method: Callable[..., T], request: Any) -> T:
        try:
            return method(request, metadata=self._metadata, timeout=self.timeout)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None

    def list_scenes(self) -> List[SceneInfo]:
        """The built-in scenes, sorted by name."""
        return _drive(self, self._list_scenes())

    def init(
        self,
        scene: Optional[str] = None,
        scene_toml: Optional[str] = None,
        parameters: Optional[Mapping[str, float]] = None,
        overrides: Optional[Sequence[str]] = None,
    ) -> "Session":
        """A new session from a built-in ``scene`` or an inline ``scene_toml`` (exactly one), with
        parameter overrides by name and scene-file overrides (``"resolution.particles=32"``)."""
        return _drive(self, self._init(scene, scene_toml, parameters, overrides))

    def step_many(
        self, steps: Sequence[Tuple["Session", float, Optional[Mapping[str, float]]]]
    ) -> List["StepResult | StepDiscarded | StepFailed | SphCosimError"]:
        """One communication step for each ``(session, step_size, inputs)``, all in one call and run
        concurrently on the server (``StepMany``); the sessions must be different sessions of this
        client's server.

        Returns one entry per step, in order, and raises nothing for a single entry: a
        :class:`StepResult`, or (not raised) the :class:`StepDiscarded`, :class:`StepFailed` or
        :class:`SphCosimError` that :meth:`Session.step` would have raised for it. Each session's
        ``time`` follows its own result.
        """
        return _drive(self, self._step_many(steps))

    def import_state(self, state: bytes) -> "Session":
        """A new session from bytes made by :meth:`Session.export_state` (on any server)."""
        return _drive(self, self._import_state(state))

    def health(self, service: str = "") -> str:
        """The grpc.health.v1 status of the server, or of one service (``"SERVING"`` when up)."""
        return _drive(self, self._health(service))

    def close(self) -> None:
        """Closes the channel (sessions stay on the server until terminated or expired)."""
        self._channel.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class _SessionOperations:
    """The state of one simulation on the server and its calls as operations (see
    :class:`_ClientOperations`); :class:`Session` and :class:`~sph_cosim.aio.AsyncSession` drive them."""

    client: Any
    id: str
    variables: List[Variable]
    time: float
    suggested_step: float
    passes: List[str]
    fluid_particles: int
    _by_name: Dict[str, Variable] = field(init=False, repr=False)
    _by_ref: Dict[int, Variable] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._by_name = {v.name: v for v in self.variables}
        self._by_ref = {v.value_reference: v for v in self.variables}

    # -- variables -------------------------------------------------------------------------------

    def variable(self, name: str) -> Variable:
        """The variable named ``name`` (KeyError listing the names otherwise)."""
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f"no variable {name!r}; this session has {sorted(self._by_name)}") from None

    def names(self, causality: Optional[str] = None) -> List[str]:
        """Variable names, optionally only those of one causality."""
        return [v.name for v in self.variables if causality is None or v.causality == causality]

    def _values(self, values: Mapping[str, float]) -> List[Any]:
        return [pb.VariableValue(value_reference=self.variable(k).value_reference, value=float(x)) for k, x in values.items()]

    def _named(self, values: Iterable[Any]) -> Dict[str, float]:
        return {self._by_ref[v.value_reference].name: v.value for v in values}

    # -- operations ------------------------------------------------------------------------------

    def _step_request(self, step_size: float, inputs: Optional[Mapping[str, float]]) -> Any:
        return pb.StepRequest(
            session_id=self.id,
            current_time=self.time,
            step_size=float(step_size),
            inputs=self._values(inputs or {}),
        )

    def _step(self, step_size: float, inputs: Optional[Mapping[str, float]]) -> "Operation[StepResult]":
        r = yield ("Step", self._step_request(step_size, inputs))
        result = self._result(r)
        if isinstance(result, (StepDiscarded, StepFailed)):
            raise result
        return result

    def _result(self, r: Any) -> "StepResult | StepDiscarded | StepFailed":
        """A step's reply as its result, or the exception it means; the session's time follows it."""
        diagnostics = _diagnostics(r.diagnostics)
        self.time = r.time
        if r.status == pb.DISCARD:
            return StepDiscarded(r.message, r.time, diagnostics, r.substeps)
        if r.status != pb.OK:
            return StepFailed(r.message or "step failed", r.time)
        return StepResult(
            time=r.time,
            outputs=self._named(r.outputs),
            bodies=[_body(b) for b in r.bodies],
            substeps=r.substeps,
            wall_seconds=r.wall_seconds,
            diagnostics=diagnostics,
        )

    def _forces(self, body: Optional[str]) -> "Operation[List[BodyForces]]":
        r = yield ("GetForces", pb.GetForcesRequest(session_id=self.id, body=body or ""))
        return [_body(b) for b in r.bodies]

    def _get(self, names: Optional[Sequence[str]]) -> "Operation[Dict[str, float]]":
        if isinstance(names, str):
            names = [names]
        refs = [self.variable(n).value_reference for n in names] if names is not None else []
        r = yield ("GetVariables", pb.GetVariablesRequest(session_id=self.id, value_references=refs))
        return self._named(r.values)

    def _set(self, values: Mapping[str, float]) -> "Operation[None]":
        yield ("SetVariables", pb.SetVariablesRequest(session_id=self.id, values=self._values(values)))

    def _save(self) -> "Operation[str]":
        r = yield ("SaveState", pb.SaveStateRequest(session_id=self.id))
        return r.state_id

    def _restore(self, state_id: str) -> "Operation[float]":
        r = yield ("RestoreState", pb.RestoreStateRequest(session_id=self.id, state_id=state_id))
        self.time = r.time
        return r.time

    def _free_state(self, state_id: str) -> "Operation[int]":
        r = yield ("FreeState", pb.FreeStateRequest(session_id=self.id, state_id=state_id))
        return int(r.saved_states)

    def _reset(self) -> "Operation[float]":
        r = yield ("Reset", pb.ResetRequest(session_id=self.id))
        self.time = r.time
        return r.time

    def _export_state(self) -> "Operation[bytes]":
        r = yield ("ExportState", pb.ExportStateRequest(session_id=self.id))
        return r.state

    def _fields_request(self, names: Optional[Sequence[str]], stride: int) -> Tuple[List[str], Any]:
        wanted = list(FIELD_NAMES if names is None else names)
        return wanted, pb.GetFieldsRequest(session_id=self.id, fields=wanted, stride=max(int(stride), 0))

    @staticmethod
    def _fields_arrays(wanted: List[str], chunks: Iterable[Any]) -> Dict[str, np.ndarray]:
        parts: Dict[str, List[np.ndarray]] = {n: [] for n in wanted}
        total = 0
        for chunk in chunks:
            total = chunk.total
            for n in wanted:
                dtype = np.uint32 if n in ("kind", "level") else np.float64
                parts[n].append(np.asarray(getattr(chunk, n), dtype=dtype))
        out = {n: (np.concatenate(p) if p else np.empty(0)) for n, p in parts.items()}
        for n, a in out.items():
            if len(a) != total:
                raise RuntimeError(f"field {n}: {len(a)} values for {total} particles")
        return out

    def _render(self, width: int, window: Optional[Tuple[float, float, float, float]], png: bool) -> "Operation[Any]":
        cx, cy, hw, hh = window if window is not None else (0.0, 0.0, 0.0, 0.0)
        req = pb.RenderRequest(
            session_id=self.id, width=int(width), center_x=cx, center_y=cy, half_width=hw, half_height=hh, png=png
        )
        r = yield ("Render", req)
        return r

    @staticmethod
    def _rgb(r: Any) -> np.ndarray:
        return np.frombuffer(r.rgb, dtype=np.uint8).reshape(r.height, r.width, 3)

    def _close(self) -> "Operation[None]":
        from .errors import NotFound

        try:
            yield ("Terminate", pb.TerminateRequest(session_id=self.id))
        except NotFound:
            pass


class Session(_SessionOperations):
    """One simulation on the server. Use as a context manager to terminate it on exit."""

    client: Client

    # -- stepping --------------------------------------------------------------------------------

    def step(self, step_size: float, inputs: Optional[Mapping[str, float]] = None) -> StepResult:
        """Advances by ``step_size`` seconds with ``inputs`` (by name) applied from the step's start.

        Raises :class:`StepDiscarded` when an engine guard tripped (the session is back at its time
        before the step) and :class:`StepFailed` on status ERROR.
        """
        return _drive(self.client, self._step(step_size, inputs))

    def forces(self, body: Optional[str] = None) -> List[BodyForces]:
        """Forces on every body (or one) at the session time; empty for a scene without bodies."""
        return _drive(self.client, self._forces(body))

    def get(self, names: Optional[Sequence[str]] = None) -> Dict[str, float]:
        """Current values by name (all variables when ``names`` is None)."""
        return _drive(self.client, self._get(names))

    def set(self, values: Mapping[str, float]) -> None:
        """Writes inputs and tunable parameters by name, all or nothing."""
        _drive(self.client, self._set(values))

    # -- snapshots -------------------------------------------------------------------------------

    def save(self) -> str:
        """Saves the state in server memory; returns its id."""
        return _drive(self.client, self._save())

    def restore(self, state_id: str) -> float:
        """Restores a saved state; returns (and adopts) its time."""
        return _drive(self.client, self._restore(state_id))

    def free_state(self, state_id: str) -> int:
        """Frees a saved state (FMI's ``fmi3FreeFMUState``); returns how many the session still holds."""
        return _drive(self.client, self._free_state(state_id))

    def reset(self) -> float:
        """Back to the state Init made (FMI's ``fmi3Reset``); saved states are kept. Returns the time."""
        return _drive(self.client, self._reset())

    def export_state(self) -> bytes:
        """The whole state as versioned bytes, for :meth:`Client.import_state` on any server."""
        return _drive(self.client, self._export_state())

    # -- fields ----------------------------------------------------------------------------------

    def fields(self, names: Optional[Sequence[str]] = None, stride: int = 1) -> Dict[str, np.ndarray]:
        """Particle fields as numpy arrays (all of :data:`FIELD_NAMES` when ``names`` is None), every
        ``stride``-th particle in particle-id order. ``kind`` is uint32 (0 fluid, 1 wall, 2 body)."""
        wanted, req = self._fields_request(names, stride)
        try:
            stream = self.client._stub.GetFields(req, metadata=self.client._metadata, timeout=self.client.timeout)
            return self._fields_arrays(wanted, stream)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None

    # -- pictures --------------------------------------------------------------------------------

    def render(
        self,
        width: int = 640,
        window: Optional[Tuple[float, float, float, float]] = None,
    ) -> np.ndarray:
        """The vorticity picture of the session now (the frame ``sph-cosim swim`` draws) as an RGB
        array of shape (height, width, 3), dtype uint8. ``window`` is (centre x, centre y, half
        width, half height) in world units; by default 3 L x 1.5 L around the first undulating body,
        else the whole domain."""
        return self._rgb(_drive(self.client, self._render(width, window, png=False)))

    def render_png(self, width: int = 640, window: Optional[Tuple[float, float, float, float]] = None) -> bytes:
        """As :meth:`render`, encoded as PNG bytes by the server."""
        return _drive(self.client, self._render(width, window, png=True)).png

    # -- life cycle ------------------------------------------------------------------------------

    def close(self) -> None:
        """Terminates the session on the server (a session already gone is not an error here)."""
        _drive(self.client, self._close())

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
