"""How the package compiles: its XLA options, per program and per process."""

import os
import platform
import subprocess
import sys

import jax
import jax.numpy as jnp
import pytest

import locad_jax
from locad_jax.numerics import compiler


def test_the_model_s_programs_have_no_ynnpack_fusions_and_nest_in_other_transforms():
    f = lambda x: jnp.sum(x * x, axis=1)  # noqa: E731
    x = jnp.ones((64, 30, 17))
    assert dict(compiler.options()) == compiler.CPU_OPTIONS       # this machine: a CPU
    assert "__ynn_fusion" in jax.jit(f).lower(x).compile().as_text()      # XLA's default here
    ours = compiler.jit(f)
    assert "__ynn_fusion" not in ours.lower(x).compile().as_text()
    assert float(jax.jit(lambda x: ours(x).sum())(x)) == float(ours(x).sum()) == 64 * 17 * 30.0
    assert float(jax.grad(lambda x: ours(x).sum())(x).sum()) == 2 * x.size


def _xla_flags(env):
    code = "import os, locad_jax; print(os.environ.get('XLA_FLAGS', ''))"
    out = subprocess.run([sys.executable, "-c", code], env={**os.environ, **env},
                         capture_output=True, text=True, check=True)
    return out.stdout.strip()


@pytest.mark.skipif(not (locad_jax._FLAG_JAXLIB[0]
                         <= tuple(int(v) for v in jax.lib.__version__.split(".")[:2])
                         < locad_jax._FLAG_JAXLIB[1]), reason="jaxlib outside the measured range")
def test_import_sets_the_loop_scheduler_and_instruction_set_flags_unless_told_otherwise():
    base = {"XLA_FLAGS": "", "LOCAD_JAX_NO_XLA_FLAGS": ""}
    ours = " ".join(locad_jax._import_flags())
    assert ours.startswith(f"{locad_jax.CPU_LOOP_FLAG} {locad_jax.CPU_SCHEDULER_FLAG}")
    if platform.machine().lower() in ("x86_64", "amd64"):
        assert ours.endswith(f" {locad_jax.CPU_ISA_FLAG}")
    assert _xla_flags(base) == ours
    given = "--xla_force_host_platform_device_count=2"
    assert _xla_flags({**base, "XLA_FLAGS": given}) == f"{given} {ours}"
    mine = ("--xla_cpu_enable_concurrency_optimized_scheduler=true --xla_cpu_max_isa=AVX512"
            " --xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=0")
    assert _xla_flags({**base, "XLA_FLAGS": mine}) == mine
    assert _xla_flags({**base, "LOCAD_JAX_NO_XLA_FLAGS": "1"}) == ""


@pytest.mark.slow   # three experiments' programs compiled twice (run and inspected)
def test_the_model_s_programs_use_no_cpu_dependent_library_or_estimate(monkeypatch):
    """Machine independence (docs/SCALING.md): the compiled population programs call no
    LAPACK (scipy's OpenBLAS picks kernels, and so rounding, by CPU), no ``rsqrt``
    (XLA's float64 ``rsqrt`` is a hardware estimate plus Newton steps on AVX-512 CPUs)
    and no function of the C library (XLA calls it for float64 sine, cosine, arctangent,
    logarithm and power: numerics/trig.py, portable.power and portable.normal instead)."""
    from locad_jax.population import simulation
    from locad_jax.workflows import experiments, runner

    texts = []
    jitted = simulation._population_jit

    def spy(*args, **kwargs):
        texts.append(jitted.lower(*args, **kwargs).compile().as_text())
        return jitted(*args, **kwargs)

    monkeypatch.setattr(simulation, "_population_jit", spy)
    for name in ("classic-split-belt", "exo-positive", "safety-split-0.7"):
        runner.run(experiments.get(name), 2, 0, 40)
    assert len(texts) == 3
    for text in texts:
        assert "custom-call" not in text and " rsqrt(" not in text
        for op in (" sine(", " cosine(", " tan(", " atan2(", " log(", " log-plus-one(", " power("):
            assert op not in text, op
        assert " exponential(" in text      # the inspected text is the model's program
