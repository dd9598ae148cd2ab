from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Causality(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    CAUSALITY_UNSPECIFIED: _ClassVar[Causality]
    PARAMETER: _ClassVar[Causality]
    INPUT: _ClassVar[Causality]
    OUTPUT: _ClassVar[Causality]

class StepStatus(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    STEP_STATUS_UNSPECIFIED: _ClassVar[StepStatus]
    OK: _ClassVar[StepStatus]
    DISCARD: _ClassVar[StepStatus]
    ERROR: _ClassVar[StepStatus]

class ParticleKind(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    PARTICLE_KIND_FLUID: _ClassVar[ParticleKind]
    PARTICLE_KIND_WALL: _ClassVar[ParticleKind]
    PARTICLE_KIND_BODY: _ClassVar[ParticleKind]
CAUSALITY_UNSPECIFIED: Causality
PARAMETER: Causality
INPUT: Causality
OUTPUT: Causality
STEP_STATUS_UNSPECIFIED: StepStatus
OK: StepStatus
DISCARD: StepStatus
ERROR: StepStatus
PARTICLE_KIND_FLUID: ParticleKind
PARTICLE_KIND_WALL: ParticleKind
PARTICLE_KIND_BODY: ParticleKind

class Vec2(_message.Message):
    __slots__ = ("x", "y")
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    x: float
    y: float
    def __init__(self, x: _Optional[float] = ..., y: _Optional[float] = ...) -> None: ...

class SceneInfo(_message.Message):
    __slots__ = ("name", "description")
    NAME_FIELD_NUMBER: _ClassVar[int]
    DESCRIPTION_FIELD_NUMBER: _ClassVar[int]
    name: str
    description: str
    def __init__(self, name: _Optional[str] = ..., description: _Optional[str] = ...) -> None: ...

class ModelDescription(_message.Message):
    __slots__ = ("variables",)
    VARIABLES_FIELD_NUMBER: _ClassVar[int]
    variables: _containers.RepeatedCompositeFieldContainer[Variable]
    def __init__(self, variables: _Optional[_Iterable[_Union[Variable, _Mapping]]] = ...) -> None: ...

class Variable(_message.Message):
    __slots__ = ("name", "value_reference", "causality", "unit", "start", "min", "max", "description")
    NAME_FIELD_NUMBER: _ClassVar[int]
    VALUE_REFERENCE_FIELD_NUMBER: _ClassVar[int]
    CAUSALITY_FIELD_NUMBER: _ClassVar[int]
    UNIT_FIELD_NUMBER: _ClassVar[int]
    START_FIELD_NUMBER: _ClassVar[int]
    MIN_FIELD_NUMBER: _ClassVar[int]
    MAX_FIELD_NUMBER: _ClassVar[int]
    DESCRIPTION_FIELD_NUMBER: _ClassVar[int]
    name: str
    value_reference: int
    causality: Causality
    unit: str
    start: float
    min: float
    max: float
    description: str
    def __init__(self, name: _Optional[str] = ..., value_reference: _Optional[int] = ..., causality: _Optional[_Union[Causality, str]] = ..., unit: _Optional[str] = ..., start: _Optional[float] = ..., min: _Optional[float] = ..., max: _Optional[float] = ..., description: _Optional[str] = ...) -> None: ...

class VariableValue(_message.Message):
    __slots__ = ("value_reference", "value")
    VALUE_REFERENCE_FIELD_NUMBER: _ClassVar[int]
    VALUE_FIELD_NUMBER: _ClassVar[int]
    value_reference: int
    value: float
    def __init__(self, value_reference: _Optional[int] = ..., value: _Optional[float] = ...) -> None: ...

class BodyForces(_message.Message):
    __slots__ = ("name", "force", "pressure_force", "viscous_force", "torque", "power", "position", "angle", "velocity", "angular_velocity", "pressure_torque", "viscous_torque")
    NAME_FIELD_NUMBER: _ClassVar[int]
    FORCE_FIELD_NUMBER: _ClassVar[int]
    PRESSURE_FORCE_FIELD_NUMBER: _ClassVar[int]
    VISCOUS_FORCE_FIELD_NUMBER: _ClassVar[int]
    TORQUE_FIELD_NUMBER: _ClassVar[int]
    POWER_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    ANGLE_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    ANGULAR_VELOCITY_FIELD_NUMBER: _ClassVar[int]
    PRESSURE_TORQUE_FIELD_NUMBER: _ClassVar[int]
    VISCOUS_TORQUE_FIELD_NUMBER: _ClassVar[int]
    name: str
    force: Vec2
    pressure_force: Vec2
    viscous_force: Vec2
    torque: float
    power: float
    position: Vec2
    angle: float
    velocity: Vec2
    angular_velocity: float
    pressure_torque: float
    viscous_torque: float
    def __init__(self, name: _Optional[str] = ..., force: _Optional[_Union[Vec2, _Mapping]] = ..., pressure_force: _Optional[_Union[Vec2, _Mapping]] = ..., viscous_force: _Optional[_Union[Vec2, _Mapping]] = ..., torque: _Optional[float] = ..., power: _Optional[float] = ..., position: _Optional[_Union[Vec2, _Mapping]] = ..., angle: _Optional[float] = ..., velocity: _Optional[_Union[Vec2, _Mapping]] = ..., angular_velocity: _Optional[float] = ..., pressure_torque: _Optional[float] = ..., viscous_torque: _Optional[float] = ...) -> None: ...

class Diagnostics(_message.Message):
    __slots__ = ("max_speed_over_c0", "max_density_deviation", "kinetic_energy", "max_speed", "time_step", "free_surface_particles", "guard")
    MAX_SPEED_OVER_C0_FIELD_NUMBER: _ClassVar[int]
    MAX_DENSITY_DEVIATION_FIELD_NUMBER: _ClassVar[int]
    KINETIC_ENERGY_FIELD_NUMBER: _ClassVar[int]
    MAX_SPEED_FIELD_NUMBER: _ClassVar[int]
    TIME_STEP_FIELD_NUMBER: _ClassVar[int]
    FREE_SURFACE_PARTICLES_FIELD_NUMBER: _ClassVar[int]
    GUARD_FIELD_NUMBER: _ClassVar[int]
    max_speed_over_c0: float
    max_density_deviation: float
    kinetic_energy: float
    max_speed: float
    time_step: float
    free_surface_particles: int
    guard: str
    def __init__(self, max_speed_over_c0: _Optional[float] = ..., max_density_deviation: _Optional[float] = ..., kinetic_energy: _Optional[float] = ..., max_speed: _Optional[float] = ..., time_step: _Optional[float] = ..., free_surface_particles: _Optional[int] = ..., guard: _Optional[str] = ...) -> None: ...

class ListScenesRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class ListScenesResponse(_message.Message):
    __slots__ = ("scenes",)
    SCENES_FIELD_NUMBER: _ClassVar[int]
    scenes: _containers.RepeatedCompositeFieldContainer[SceneInfo]
    def __init__(self, scenes: _Optional[_Iterable[_Union[SceneInfo, _Mapping]]] = ...) -> None: ...

class InitRequest(_message.Message):
    __slots__ = ("scene", "scene_toml", "parameters", "overrides")
    class ParametersEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: float
        def __init__(self, key: _Optional[str] = ..., value: _Optional[float] = ...) -> None: ...
    SCENE_FIELD_NUMBER: _ClassVar[int]
    SCENE_TOML_FIELD_NUMBER: _ClassVar[int]
    PARAMETERS_FIELD_NUMBER: _ClassVar[int]
    OVERRIDES_FIELD_NUMBER: _ClassVar[int]
    scene: str
    scene_toml: str
    parameters: _containers.ScalarMap[str, float]
    overrides: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, scene: _Optional[str] = ..., scene_toml: _Optional[str] = ..., parameters: _Optional[_Mapping[str, float]] = ..., overrides: _Optional[_Iterable[str]] = ...) -> None: ...

class InitResponse(_message.Message):
    __slots__ = ("session_id", "model", "time", "suggested_step", "passes", "fluid_particles", "ghost_particles")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    MODEL_FIELD_NUMBER: _ClassVar[int]
    TIME_FIELD_NUMBER: _ClassVar[int]
    SUGGESTED_STEP_FIELD_NUMBER: _ClassVar[int]
    PASSES_FIELD_NUMBER: _ClassVar[int]
    FLUID_PARTICLES_FIELD_NUMBER: _ClassVar[int]
    GHOST_PARTICLES_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    model: ModelDescription
    time: float
    suggested_step: float
    passes: _containers.RepeatedScalarFieldContainer[str]
    fluid_particles: int
    ghost_particles: int
    def __init__(self, session_id: _Optional[str] = ..., model: _Optional[_Union[ModelDescription, _Mapping]] = ..., time: _Optional[float] = ..., suggested_step: _Optional[float] = ..., passes: _Optional[_Iterable[str]] = ..., fluid_particles: _Optional[int] = ..., ghost_particles: _Optional[int] = ...) -> None: ...

class StepRequest(_message.Message):
    __slots__ = ("session_id", "current_time", "step_size", "inputs")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    CURRENT_TIME_FIELD_NUMBER: _ClassVar[int]
    STEP_SIZE_FIELD_NUMBER: _ClassVar[int]
    INPUTS_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    current_time: float
    step_size: float
    inputs: _containers.RepeatedCompositeFieldContainer[VariableValue]
    def __init__(self, session_id: _Optional[str] = ..., current_time: _Optional[float] = ..., step_size: _Optional[float] = ..., inputs: _Optional[_Iterable[_Union[VariableValue, _Mapping]]] = ...) -> None: ...

class StepResponse(_message.Message):
    __slots__ = ("status", "message", "time", "outputs", "bodies", "substeps", "wall_seconds", "diagnostics")
    STATUS_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    TIME_FIELD_NUMBER: _ClassVar[int]
    OUTPUTS_FIELD_NUMBER: _ClassVar[int]
    BODIES_FIELD_NUMBER: _ClassVar[int]
    SUBSTEPS_FIELD_NUMBER: _ClassVar[int]
    WALL_SECONDS_FIELD_NUMBER: _ClassVar[int]
    DIAGNOSTICS_FIELD_NUMBER: _ClassVar[int]
    status: StepStatus
    message: str
    time: float
    outputs: _containers.RepeatedCompositeFieldContainer[VariableValue]
    bodies: _containers.RepeatedCompositeFieldContainer[BodyForces]
    substeps: int
    wall_seconds: float
    diagnostics: Diagnostics
    def __init__(self, status: _Optional[_Union[StepStatus, str]] = ..., message: _Optional[str] = ..., time: _Optional[float] = ..., outputs: _Optional[_Iterable[_Union[VariableValue, _Mapping]]] = ..., bodies: _Optional[_Iterable[_Union[BodyForces, _Mapping]]] = ..., substeps: _Optional[int] = ..., wall_seconds: _Optional[float] = ..., diagnostics: _Optional[_Union[Diagnostics, _Mapping]] = ...) -> None: ...

class StepManyRequest(_message.Message):
    __slots__ = ("steps",)
    STEPS_FIELD_NUMBER: _ClassVar[int]
    steps: _containers.RepeatedCompositeFieldContainer[StepRequest]
    def __init__(self, steps: _Optional[_Iterable[_Union[StepRequest, _Mapping]]] = ...) -> None: ...

class StepManyResult(_message.Message):
    __slots__ = ("code", "error", "step")
    CODE_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    code: int
    error: str
    step: StepResponse
    def __init__(self, code: _Optional[int] = ..., error: _Optional[str] = ..., step: _Optional[_Union[StepResponse, _Mapping]] = ...) -> None: ...

class StepManyResponse(_message.Message):
    __slots__ = ("results",)
    RESULTS_FIELD_NUMBER: _ClassVar[int]
    results: _containers.RepeatedCompositeFieldContainer[StepManyResult]
    def __init__(self, results: _Optional[_Iterable[_Union[StepManyResult, _Mapping]]] = ...) -> None: ...

class GetForcesRequest(_message.Message):
    __slots__ = ("session_id", "body")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    BODY_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    body: str
    def __init__(self, session_id: _Optional[str] = ..., body: _Optional[str] = ...) -> None: ...

class GetForcesResponse(_message.Message):
    __slots__ = ("time", "bodies")
    TIME_FIELD_NUMBER: _ClassVar[int]
    BODIES_FIELD_NUMBER: _ClassVar[int]
    time: float
    bodies: _containers.RepeatedCompositeFieldContainer[BodyForces]
    def __init__(self, time: _Optional[float] = ..., bodies: _Optional[_Iterable[_Union[BodyForces, _Mapping]]] = ...) -> None: ...

class GetVariablesRequest(_message.Message):
    __slots__ = ("session_id", "value_references")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    VALUE_REFERENCES_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    value_references: _containers.RepeatedScalarFieldContainer[int]
    def __init__(self, session_id: _Optional[str] = ..., value_references: _Optional[_Iterable[int]] = ...) -> None: ...

class GetVariablesResponse(_message.Message):
    __slots__ = ("time", "values")
    TIME_FIELD_NUMBER: _ClassVar[int]
    VALUES_FIELD_NUMBER: _ClassVar[int]
    time: float
    values: _containers.RepeatedCompositeFieldContainer[VariableValue]
    def __init__(self, time: _Optional[float] = ..., values: _Optional[_Iterable[_Union[VariableValue, _Mapping]]] = ...) -> None: ...

class SetVariablesRequest(_message.Message):
    __slots__ = ("session_id", "values")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    VALUES_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    values: _containers.RepeatedCompositeFieldContainer[VariableValue]
    def __init__(self, session_id: _Optional[str] = ..., values: _Optional[_Iterable[_Union[VariableValue, _Mapping]]] = ...) -> None: ...

class SetVariablesResponse(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class SaveStateRequest(_message.Message):
    __slots__ = ("session_id",)
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    def __init__(self, session_id: _Optional[str] = ...) -> None: ...

class SaveStateResponse(_message.Message):
    __slots__ = ("state_id",)
    STATE_ID_FIELD_NUMBER: _ClassVar[int]
    state_id: str
    def __init__(self, state_id: _Optional[str] = ...) -> None: ...

class RestoreStateRequest(_message.Message):
    __slots__ = ("session_id", "state_id")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    STATE_ID_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    state_id: str
    def __init__(self, session_id: _Optional[str] = ..., state_id: _Optional[str] = ...) -> None: ...

class RestoreStateResponse(_message.Message):
    __slots__ = ("time",)
    TIME_FIELD_NUMBER: _ClassVar[int]
    time: float
    def __init__(self, time: _Optional[float] = ...) -> None: ...

class FreeStateRequest(_message.Message):
    __slots__ = ("session_id", "state_id")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    STATE_ID_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    state_id: str
    def __init__(self, session_id: _Optional[str] = ..., state_id: _Optional[str] = ...) -> None: ...

class FreeStateResponse(_message.Message):
    __slots__ = ("saved_states",)
    SAVED_STATES_FIELD_NUMBER: _ClassVar[int]
    saved_states: int
    def __init__(self, saved_states: _Optional[int] = ...) -> None: ...

class ResetRequest(_message.Message):
    __slots__ = ("session_id",)
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    def __init__(self, session_id: _Optional[str] = ...) -> None: ...

class ResetResponse(_message.Message):
    __slots__ = ("time",)
    TIME_FIELD_NUMBER: _ClassVar[int]
    time: float
    def __init__(self, time: _Optional[float] = ...) -> None: ...

class ExportStateRequest(_message.Message):
    __slots__ = ("session_id",)
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    def __init__(self, session_id: _Optional[str] = ...) -> None: ...

class ExportStateResponse(_message.Message):
    __slots__ = ("state",)
    STATE_FIELD_NUMBER: _ClassVar[int]
    state: bytes
    def __init__(self, state: _Optional[bytes] = ...) -> None: ...

class ImportStateRequest(_message.Message):
    __slots__ = ("state",)
    STATE_FIELD_NUMBER: _ClassVar[int]
    state: bytes
    def __init__(self, state: _Optional[bytes] = ...) -> None: ...

class ImportStateResponse(_message.Message):
    __slots__ = ("session_id", "time", "model", "suggested_step", "passes", "fluid_particles")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    TIME_FIELD_NUMBER: _ClassVar[int]
    MODEL_FIELD_NUMBER: _ClassVar[int]
    SUGGESTED_STEP_FIELD_NUMBER: _ClassVar[int]
    PASSES_FIELD_NUMBER: _ClassVar[int]
    FLUID_PARTICLES_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    time: float
    model: ModelDescription
    suggested_step: float
    passes: _containers.RepeatedScalarFieldContainer[str]
    fluid_particles: int
    def __init__(self, session_id: _Optional[str] = ..., time: _Optional[float] = ..., model: _Optional[_Union[ModelDescription, _Mapping]] = ..., suggested_step: _Optional[float] = ..., passes: _Optional[_Iterable[str]] = ..., fluid_particles: _Optional[int] = ...) -> None: ...

class RenderRequest(_message.Message):
    __slots__ = ("session_id", "width", "center_x", "center_y", "half_width", "half_height", "png")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    WIDTH_FIELD_NUMBER: _ClassVar[int]
    CENTER_X_FIELD_NUMBER: _ClassVar[int]
    CENTER_Y_FIELD_NUMBER: _ClassVar[int]
    HALF_WIDTH_FIELD_NUMBER: _ClassVar[int]
    HALF_HEIGHT_FIELD_NUMBER: _ClassVar[int]
    PNG_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    width: int
    center_x: float
    center_y: float
    half_width: float
    half_height: float
    png: bool
    def __init__(self, session_id: _Optional[str] = ..., width: _Optional[int] = ..., center_x: _Optional[float] = ..., center_y: _Optional[float] = ..., half_width: _Optional[float] = ..., half_height: _Optional[float] = ..., png: _Optional[bool] = ...) -> None: ...

class RenderResponse(_message.Message):
    __slots__ = ("time", "width", "height", "rgb", "png", "scale")
    TIME_FIELD_NUMBER: _ClassVar[int]
    WIDTH_FIELD_NUMBER: _ClassVar[int]
    HEIGHT_FIELD_NUMBER: _ClassVar[int]
    RGB_FIELD_NUMBER: _ClassVar[int]
    PNG_FIELD_NUMBER: _ClassVar[int]
    SCALE_FIELD_NUMBER: _ClassVar[int]
    time: float
    width: int
    height: int
    rgb: bytes
    png: bytes
    scale: float
    def __init__(self, time: _Optional[float] = ..., width: _Optional[int] = ..., height: _Optional[int] = ..., rgb: _Optional[bytes] = ..., png: _Optional[bytes] = ..., scale: _Optional[float] = ...) -> None: ...

class GetFieldsRequest(_message.Message):
    __slots__ = ("session_id", "fields", "stride")
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    FIELDS_FIELD_NUMBER: _ClassVar[int]
    STRIDE_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    fields: _containers.RepeatedScalarFieldContainer[str]
    stride: int
    def __init__(self, session_id: _Optional[str] = ..., fields: _Optional[_Iterable[str]] = ..., stride: _Optional[int] = ...) -> None: ...

class FieldChunk(_message.Message):
    __slots__ = ("time", "offset", "total", "count", "x", "y", "u", "v", "pressure", "density", "kind", "level")
    TIME_FIELD_NUMBER: _ClassVar[int]
    OFFSET_FIELD_NUMBER: _ClassVar[int]
    TOTAL_FIELD_NUMBER: _ClassVar[int]
    COUNT_FIELD_NUMBER: _ClassVar[int]
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    U_FIELD_NUMBER: _ClassVar[int]
    V_FIELD_NUMBER: _ClassVar[int]
    PRESSURE_FIELD_NUMBER: _ClassVar[int]
    DENSITY_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    LEVEL_FIELD_NUMBER: _ClassVar[int]
    time: float
    offset: int
    total: int
    count: int
    x: _containers.RepeatedScalarFieldContainer[float]
    y: _containers.RepeatedScalarFieldContainer[float]
    u: _containers.RepeatedScalarFieldContainer[float]
    v: _containers.RepeatedScalarFieldContainer[float]
    pressure: _containers.RepeatedScalarFieldContainer[float]
    density: _containers.RepeatedScalarFieldContainer[float]
    kind: _containers.RepeatedScalarFieldContainer[int]
    level: _containers.RepeatedScalarFieldContainer[int]
    def __init__(self, time: _Optional[float] = ..., offset: _Optional[int] = ..., total: _Optional[int] = ..., count: _Optional[int] = ..., x: _Optional[_Iterable[float]] = ..., y: _Optional[_Iterable[float]] = ..., u: _Optional[_Iterable[float]] = ..., v: _Optional[_Iterable[float]] = ..., pressure: _Optional[_Iterable[float]] = ..., density: _Optional[_Iterable[float]] = ..., kind: _Optional[_Iterable[int]] = ..., level: _Optional[_Iterable[int]] = ...) -> None: ...

class TerminateRequest(_message.Message):
    __slots__ = ("session_id",)
    SESSION_ID_FIELD_NUMBER: _ClassVar[int]
    session_id: str
    def __init__(self, session_id: _Optional[str] = ...) -> None: ...

class TerminateResponse(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...
