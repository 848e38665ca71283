"""locad_jax: a vectorised JAX simulator of the LocAd locomotor adaptation model.

Seethapathi, Clark & Srinivasan (2024), "Exploration-based learning of a
stabilizing controller predicts locomotor adaptation", Nat. Commun.
Importing the package enables float64 (``jax_enable_x64``). The public names
below are imported on first use, so that ``locad experiments`` and
``locad --help`` start without importing JAX.
"""

import importlib
import os
import sys
import types

if "jax" in sys.modules:
    sys.modules["jax"].config.update("jax_enable_x64", True)
else:
    os.environ["JAX_ENABLE_X64"] = "1"   # read by JAX when it is first imported

__version__ = "0.1.0"

_PUBLIC = {
    "constants": None, "NO_EXO": "devices", "Exoskeleton": "devices", "Quadrature": "halfstep",
    "Noise": "noise", "Config": "params", "Params": "params", "RECORD_FIELDS": "params",
    "replace_params": "params", "BeltSchedule": "schedule", "make_schedule": "schedule",
    "pad_schedule": "schedule", "SimResult": "simulate", "init_population_carry": "simulate",
    "participant_keys": "simulate", "simulate": "simulate", "simulate_population": "simulate",
    "Carry": "strides", "init_carry": "strides", "stride": "strides", "StepOptions": "walker",
    "StepOut": "walker", "step": "walker",
}

__all__ = sorted(_PUBLIC)


def __getattr__(name):
    if name not in _PUBLIC:
        raise AttributeError(f"module 'locad_jax' has no attribute {name!r}")
    module = importlib.import_module(f".{_PUBLIC[name] or name}", __name__)
    value = module if _PUBLIC[name] is None else getattr(module, name)
    globals()[name] = value
    return value


class _Package(types.ModuleType):
    """Keeps ``locad_jax.simulate`` the function when its submodule is imported."""

    def __setattr__(self, name, value):
        if not (name == "simulate" and isinstance(value, types.ModuleType)):
            super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


def __dir__():
    return sorted(list(globals()) + __all__)
