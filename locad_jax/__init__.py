"""locad_jax: a vectorised JAX simulator of the LocAd locomotor adaptation model.

Seethapathi, Clark & Srinivasan (2024), "Exploration-based learning of a
stabilizing controller predicts locomotor adaptation", Nat. Commun.
Importing the package enables float64 (``jax_enable_x64``).
"""

import jax

jax.config.update("jax_enable_x64", True)

from . import constants  # noqa: E402
from .devices import NO_EXO, Exoskeleton  # noqa: E402
from .halfstep import Quadrature  # noqa: E402
from .noise import Noise  # noqa: E402
from .params import Config, Params, RECORD_FIELDS, replace_params  # noqa: E402
from .schedule import BeltSchedule, make_schedule, pad_schedule  # noqa: E402
from .simulate import (  # noqa: E402
    SimResult, init_population_carry, participant_keys, simulate, simulate_population)
from .strides import Carry, init_carry, stride  # noqa: E402
from .walker import StepOptions, StepOut, step  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "BeltSchedule", "Carry", "Config", "Exoskeleton", "NO_EXO", "Noise", "Params",
    "Quadrature", "RECORD_FIELDS", "SimResult", "StepOptions", "StepOut", "constants",
    "init_carry", "init_population_carry", "make_schedule", "pad_schedule", "participant_keys", "replace_params",
    "simulate", "simulate_population", "step", "stride",
]
