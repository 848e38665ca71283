"""locad_jax: a vectorised JAX simulator of the LocAd locomotor adaptation model.

Seethapathi, Clark & Srinivasan (2024), "Exploration-based learning of a
stabilizing controller predicts locomotor adaptation", Nat. Commun.

The package's layers are sub-packages: :mod:`locad_jax.numerics` (compilation
and small numerics), :mod:`locad_jax.model` (one participant: the plant, the
components and the stride), :mod:`locad_jax.population` (the stride loop,
populations, gradients, gait analysis), :mod:`locad_jax.workflows`
(experiments, runs, tables, sweeps, comparisons, fits), :mod:`locad_jax.cli`
(the ``locad`` command) and :mod:`locad_jax.tools` (benchmarks, golden
replay). The public names below are imported on first use (PEP 562), so that
``locad experiments`` and ``locad --help`` start without JAX; the model and
population layers import no pandas, matplotlib or tqdm.

Importing the package enables float64 (``jax_enable_x64``) for the whole
process: the model is float64 by design (the golden tests' tolerances). Set
``LOCAD_JAX_NO_X64=1`` before the import to leave JAX's setting alone: the
model then computes at the process's precision (float32 unless the process
enables x64 itself; docs/PERFORMANCE.md, "float32").

Before JAX starts its CPU backend, importing the package also sets three XLA
options for the process (``XLA_FLAGS``). It has XLA's CPU compiler emit each loop
that touches less than 1 GB as one kernel (the backend option
``xla_cpu_small_while_loop_byte_threshold``; XLA's default hoists only the smallest
loops, and the model's stride loop otherwise runs as hundreds of kernels per stride,
each dispatched by XLA's runtime: docs/PERFORMANCE.md). It turns off XLA's
concurrency-optimised thunk scheduler (on a CPU it spreads the model's many small
kernels over threads, and the hand-offs cost more than they gain). And, on x86-64, it
limits XLA's code to AVX2 (``--xla_cpu_max_isa=AVX2``): on a CPU with AVX-512, XLA's
wider vectors fuse multiplies and adds differently, and the numbers differ from an
AVX2 CPU's after a few dozen strides; limited, they are the same bits
(docs/SCALING.md). jaxlib ignores these options per program, so they apply to every
program of the process (on an AVX2 CPU the instruction set changes nothing). Only for
the JAX versions they were measured on, where the flags exist (an unknown flag aborts
XLA), and never a flag that ``XLA_FLAGS`` already names; ``LOCAD_JAX_NO_XLA_FLAGS=1``
leaves ``XLA_FLAGS`` alone. The model's numbers are those of these options (``locad
selftest`` says whether a machine computes them).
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


#: XLA flags set at import (see above), for jaxlib versions in [low, high).
CPU_SCHEDULER_FLAG = "--xla_cpu_enable_concurrency_optimized_scheduler=false"
CPU_ISA_FLAG = "--xla_cpu_max_isa=AVX2"
CPU_LOOP_FLAG = "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=1000000000"
_FLAG_JAXLIB = ((0, 5), (0, 11))


def _backend_started() -> bool:
    if "jax" not in sys.modules:
        return False
    try:
        from jax._src import xla_bridge
        return bool(xla_bridge.backends_are_initialized())
    except Exception:   # a JAX without this private helper: assume the worst
        return True


def _import_flags() -> tuple:
    """The flags of :data:`CPU_LOOP_FLAG`, :data:`CPU_SCHEDULER_FLAG` and
    :data:`CPU_ISA_FLAG` this machine gets."""
    import platform

    isa = platform.machine().lower() in ("x86_64", "amd64")
    return (CPU_LOOP_FLAG, CPU_SCHEDULER_FLAG) + ((CPU_ISA_FLAG,) if isa else ())


def _set_xla_flags() -> None:
    flags = os.environ.get("XLA_FLAGS", "")
    if os.environ.get("LOCAD_JAX_NO_XLA_FLAGS", "") not in ("", "0") or _backend_started():
        return
    from importlib import metadata
    try:
        version = tuple(int(x) for x in metadata.version("jaxlib").split(".")[:2])
    except Exception:
        return
    if not _FLAG_JAXLIB[0] <= version < _FLAG_JAXLIB[1]:
        return
    add = [f for f in _import_flags() if f.split("=")[0].lstrip("-") not in flags]
    if add:
        os.environ["XLA_FLAGS"] = " ".join([flags, *add]).strip()


_set_xla_flags()

__version__ = "0.4.0"

#: Public name -> module defining it (None: the module itself, imported as the name).
_PUBLIC = {
    # the model of one participant
    "constants": "model.constants", "noise": "model.noise", "relax": "numerics.relax",
    "params": "model.params", "schedule": "model.schedule",
    "components": "model.components", "devices": "model.components.devices",
    "Component": "model.component", "Record": "model.component", "Column": "model.component",
    "Spec": "model.spec", "forces": "model.forces",
    "register": "model.registry", "registry": "model.registry",
    "Config": "model.config", "resolve": "model.config",
    "Controls": "model.controller",
    "Params": "model.params", "flat_params": "model.params", "replace_params": "model.params",
    "specs": "model.params",
    "BeltSchedule": "model.schedule", "make_schedule": "model.schedule",
    "pad_schedule": "model.schedule",
    "Noise": "model.noise",
    "DelayedExoskeleton": "model.components.devices", "Exoskeleton": "model.components.devices",
    "NO_EXO": "model.components.devices", "FrequencyExoskeleton": "model.components.devices",
    "Carry": "model.stride", "init_carry": "model.stride", "stride": "model.stride",
    "walk": "model.stride",
    "Environment": "model.walker", "StepOut": "model.walker", "step": "model.walker",
    # populations, gradients, gait analysis
    "SimResult": "population.loop", "init_population_carry": "population.simulation",
    "participant_keys": "population.streams", "simulate": "population.simulation",
    "simulate_population": "population.simulation",
    "simulate_population_traced": "population.simulation",
    "Gradient": "population.differentiable", "GradientFunction": "population.differentiable",
    "gradient_function": "population.differentiable",
    "value_and_grad": "population.differentiable",
    "simulate_population_checkpointed": "population.differentiable",
    "gait": "population.gait",
    "Gait": "population.gait", "floquet_multipliers": "population.gait",
    "gain_scaling_curve": "population.gait", "internal_model_at_gait": "population.gait",
    "periodic_gait": "population.gait", "stride_map": "population.gait",
    "true_gradient": "population.gait",
    # measures of records (JAX; analysis apart from simulation)
    "measures": "workflows.measures",
    # fitting to what labs record (docs/FITTING.md)
    "fitting": "workflows.fitting",
}
_MODULES = {"constants", "noise", "relax", "params", "schedule", "components", "devices",
            "forces", "registry", "gait", "measures", "fitting"}

__all__ = sorted(_PUBLIC)


def __getattr__(name):
    if name not in _PUBLIC:
        raise AttributeError(f"module 'locad_jax' has no attribute {name!r}")
    module = importlib.import_module(f".{_PUBLIC[name]}", __name__)
    value = module if name in _MODULES else getattr(module, name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_PUBLIC))
