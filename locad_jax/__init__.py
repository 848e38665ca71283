"""locad_jax: a vectorised JAX simulator of the LocAd locomotor adaptation model.

Seethapathi, Clark & Srinivasan (2024), "Exploration-based learning of a
stabilizing controller predicts locomotor adaptation", Nat. Commun.

The public names below are the model layer; they are imported on first use
(PEP 562), so that ``locad experiments`` and ``locad --help`` start without
JAX. The model layer imports no pandas, matplotlib or tqdm; the workflow
layer (``runner``, ``sweep``, ``table``, ``plots``, ``cli``,
``locad_jax.analysis``) is imported on demand.

Importing the package enables float64 (``jax_enable_x64``) for the whole
process: the model is float64 by design (the golden tests' tolerances). Set
``LOCAD_JAX_NO_X64=1`` before the import to leave JAX's setting alone: the
model then computes at the process's precision (float32 unless the process
enables x64 itself; README "float32").

Before JAX starts its CPU backend, importing the package also turns off XLA's
concurrency-optimised thunk scheduler (``XLA_FLAGS``): on a CPU it spreads
the model's many small kernels over threads, and the hand-offs cost more than
they gain (one participant's protocol 0.11 -> 0.08 s, 1,024 participants 5%
faster; README "Benchmark"). Only for the JAX versions it was measured on, where
the flag exists (an unknown flag aborts XLA), and never when ``XLA_FLAGS``
already names it; ``LOCAD_JAX_NO_XLA_FLAGS=1`` leaves ``XLA_FLAGS`` alone.
"""

import importlib
import os
import sys

if os.environ.get("LOCAD_JAX_NO_X64", "") in ("", "0"):
    if "jax" in sys.modules:
        sys.modules["jax"].config.update("jax_enable_x64", True)
    else:
        os.environ["JAX_ENABLE_X64"] = "1"   # read by JAX when it is first imported
else:
    import warnings

    # The model asks for float64 by name; without x64 JAX gives float32 and warns at
    # each request (attributed to the package's modules): expected in this mode.
    warnings.filterwarnings("ignore", message="Explicitly requested dtype",
                            module=r"locad_jax(\..*)?$")


#: XLA flag set at import (see above), for jaxlib versions in [low, high).
CPU_SCHEDULER_FLAG = "--xla_cpu_enable_concurrency_optimized_scheduler=false"
_FLAG_JAXLIB = ((0, 5), (0, 11))


def _backend_started() -> bool:
    if "jax" not in sys.modules:
        return False
    try:
        from jax._src import xla_bridge
        return bool(xla_bridge.backends_are_initialized())
    except Exception:   # a JAX without this private helper: assume the worst
        return True


def _set_cpu_scheduler_flag() -> None:
    flags = os.environ.get("XLA_FLAGS", "")
    if (os.environ.get("LOCAD_JAX_NO_XLA_FLAGS", "") not in ("", "0")
            or "xla_cpu_enable_concurrency_optimized_scheduler" in flags or _backend_started()):
        return
    from importlib import metadata
    try:
        version = tuple(int(x) for x in metadata.version("jaxlib").split(".")[:2])
    except Exception:
        return
    if _FLAG_JAXLIB[0] <= version < _FLAG_JAXLIB[1]:
        os.environ["XLA_FLAGS"] = f"{flags} {CPU_SCHEDULER_FLAG}".strip()


_set_cpu_scheduler_flag()

__version__ = "0.2.0"

#: Public name -> submodule defining it (None: the submodule itself).
_PUBLIC = {
    "constants": None, "devices": None, "objective": None, "sensing": None, "relax": None,
    "Config": "config", "RECORD_FIELDS": "config", "resolve": "config",
    "Controls": "controller",
    "Gradient": "differentiable", "GradientFunction": "differentiable",
    "gradient_function": "differentiable", "value_and_grad": "differentiable",
    "simulate_population_checkpointed": "differentiable",
    "DelayedExoskeleton": "devices", "Exoskeleton": "devices", "NO_EXO": "devices",
    "FrequencyExoskeleton": "devices",
    "Noise": "noise",
    "Params": "params", "flat_params": "params", "replace_params": "params", "specs": "params",
    "BeltSchedule": "schedule", "make_schedule": "schedule", "pad_schedule": "schedule",
    "SimResult": "simulation", "init_population_carry": "simulation",
    "participant_keys": "simulation", "simulate": "simulation",
    "simulate_population": "simulation", "simulate_population_traced": "simulation",
    "Gait": "gait", "floquet_multipliers": "gait", "gain_scaling_curve": "gait",
    "internal_model_at_gait": "gait", "periodic_gait": "gait", "stride_map": "gait",
    "true_gradient": "gait",
    "Carry": "strides", "init_carry": "strides", "stride": "strides", "walk": "strides",
    "Environment": "walker", "StepOut": "walker", "step": "walker",
}

__all__ = sorted(_PUBLIC)


def __getattr__(name):
    if name not in _PUBLIC:
        raise AttributeError(f"module 'locad_jax' has no attribute {name!r}")
    module = importlib.import_module(f".{_PUBLIC[name] or name}", __name__)
    value = module if _PUBLIC[name] is None else getattr(module, name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_PUBLIC))
