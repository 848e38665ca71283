"""locad_jax: a vectorised JAX simulator of the LocAd locomotor adaptation model.

Seethapathi, Clark & Srinivasan (2024), "Exploration-based learning of a
stabilizing controller predicts locomotor adaptation", Nat. Commun.

The model layer (this namespace) imports no pandas, matplotlib or tqdm;
the workflow layer (runner, sweep, table, plots, cli, ``locad_jax.analysis``)
is imported on demand. Importing the package enables float64
(``jax_enable_x64``).
"""

import jax

jax.config.update("jax_enable_x64", True)

from . import constants, devices, objective, sensing  # noqa: E402
from .config import RECORD_FIELDS, Config, resolve  # noqa: E402
from .controller import Controls  # noqa: E402
from .devices import NO_EXO, DelayedExoskeleton, Exoskeleton  # noqa: E402
from .noise import Noise  # noqa: E402
from .params import Params, flat_params, replace_params, specs  # noqa: E402
from .schedule import BeltSchedule, make_schedule, pad_schedule  # noqa: E402
from .simulate import (  # noqa: E402
    SimResult, init_population_carry, participant_keys, simulate, simulate_population)
from .strides import Carry, init_carry, stride, walk  # noqa: E402
from .walker import Environment, StepOut, step  # noqa: E402

__version__ = "0.2.0"

__all__ = [
    "BeltSchedule", "Carry", "Config", "Controls", "DelayedExoskeleton", "Environment",
    "Exoskeleton", "NO_EXO", "Noise", "Params", "RECORD_FIELDS", "SimResult", "StepOut",
    "constants", "devices", "flat_params", "init_carry", "init_population_carry",
    "make_schedule", "objective", "pad_schedule", "participant_keys", "replace_params",
    "resolve", "sensing", "simulate", "simulate_population", "specs", "step", "stride", "walk",
]
