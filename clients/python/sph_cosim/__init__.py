"""Python client of the sph-cosim co-simulation server.

>>> from sph_cosim import Client
>>> client = Client("127.0.0.1:50051")            # doctest: +SKIP
>>> session = client.init(scene="taylor_green")   # doctest: +SKIP
>>> session.step(session.suggested_step).outputs  # doctest: +SKIP
"""

from .client import (
    FIELD_NAMES,
    BodyForces,
    Client,
    Diagnostics,
    SceneInfo,
    Session,
    StepResult,
    Variable,
    Vec2,
)
from .errors import (
    Cancelled,
    DeadlineExceeded,
    FailedPrecondition,
    Internal,
    InvalidArgument,
    NotFound,
    ResourceExhausted,
    SphCosimError,
    StepDiscarded,
    StepFailed,
    Unauthenticated,
    Unavailable,
)

__all__ = [
    "Cancelled",
    "DeadlineExceeded",
    "FIELD_NAMES",
    "BodyForces",
    "Client",
    "Diagnostics",
    "FailedPrecondition",
    "Internal",
    "InvalidArgument",
    "NotFound",
    "ResourceExhausted",
    "SceneInfo",
    "Session",
    "SphCosimError",
    "StepDiscarded",
    "StepFailed",
    "StepResult",
    "Unauthenticated",
    "Unavailable",
    "Variable",
    "Vec2",
]
__version__ = "0.1.0"

try:  # Gymnasium is optional (`pip install sph-cosim[gym]`): with it, `import sph_cosim` registers
    import gymnasium as _gymnasium  # noqa: F401  the `sph_cosim/FishSwim-v0` environment.
except ImportError:  # pragma: no cover
    pass
else:
    from . import envs  # noqa: F401
