"""Measure derivatives through a whole adaptation: ``python -m locad_jax.tools.bench_gradients``.

Two parts (``--parts``):

* ``timing``: compile time, run time and XLA working memory of the gradient
  of the final step length asymmetry of a classic split-belt run
  (``--strides``, one participant) for 1 and for 8 parameters, in forward
  mode and in reverse mode with checkpointed blocks (``--blocks``).
* ``roughness``: along a grid of learning rates around ``--lr`` (``--grid``
  points, relative half-width ``--width``), the objective, the
  finite-difference slopes between neighbours, the forward-mode derivative
  at each point and the trend (least-squares) slope, for the exact model,
  the relaxed one (``--temperatures``) and population averages
  (``--participants``).

The objective is the step length asymmetry of the last stride
(:func:`locad_jax.workflows.measures.step_length_asymmetry` of the records
``theta_end``, ``v_belt``; relative to the fast belt), averaged over the
participants. Prints a text summary, or JSON with ``--json``.
"""

import argparse
import json
import resource
import time

import jax
import jax.numpy as jnp
import numpy as np

from ..model.config import Config
from ..numerics import compiler
from ..population import differentiable as D
from ..workflows import measures
from ..workflows.protocols import CLASSIC_SPLIT_BELT

#: The 8 parameters of the 8-parameter timing.
EIGHT = ("learning_rate", "exploration", "trust_region", "memory_rate", "memory_formation_rate",
         "cosine_power", "gain_scaling", "nominal_energy")
RECORD = ("theta_end", "v_belt")


def final_asymmetry(result):
    """(P,) step length asymmetry of the last recorded stride."""
    return measures.step_length_asymmetry(result.records["theta_end"][:, -1],
                                          result.records["v_belt"][:, -1])


def _config(n, temperature=0.0):
    return Config(n_strides=n, record=RECORD, relax=temperature)


def _memory(compiled):
    m = compiled.memory_analysis()
    if m is None:
        return None
    return int(m.temp_size_in_bytes + m.argument_size_in_bytes + m.output_size_in_bytes)


def timing(n, names, mode, block, seed=0):
    """Compile time, run time and XLA memory (bytes) of one gradient."""
    gf = D.gradient_function(final_asymmetry, names, schedule=CLASSIC_SPLIT_BELT.schedule(),
                             config=_config(n), seed=seed, participants=1, mode=mode, block=block)
    x = jnp.asarray(gf.x0)
    t0, c0 = time.perf_counter(), time.process_time()
    compiled = gf.fun.lower(x).compile()
    t1, c1 = time.perf_counter(), time.process_time()
    jax.block_until_ready(compiled(x))
    t2 = time.perf_counter()
    c2 = time.process_time()
    v, g = jax.block_until_ready(compiled(x))
    t3, c3 = time.perf_counter(), time.process_time()
    return dict(strides=n, entries=len(gf.labels), mode=gf.mode, block=block if gf.mode == "reverse" else None,
                compile_s=round(t1 - t0, 2), compile_cpu_s=round(c1 - c0, 2), run_s=round(t3 - t2, 3),
                run_cpu_s=round(c3 - c2, 3), xla_bytes=_memory(compiled),
                max_rss_mb=round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
                finite=bool(np.all(np.isfinite(np.asarray(g)))))


def roughness(n, lr, grid, width, participants, temperature, seed=0):
    """Objective and derivatives along a learning-rate grid (forward mode, one compile)."""
    rates = lr * np.linspace(1 - width, 1 + width, grid)
    gf = D.gradient_function(final_asymmetry, ["learning_rate"],
                             schedule=CLASSIC_SPLIT_BELT.schedule(),
                             config=_config(n, temperature), seed=seed,
                             participants=participants, mode="forward")
    t0, c0 = time.perf_counter(), time.process_time()
    v, g = jax.block_until_ready(compiler.jit(jax.vmap(gf.fun))(jnp.asarray(rates)[:, None]))
    elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
    v, g = np.asarray(v), np.asarray(g)[:, 0]
    fd = np.diff(v) / np.diff(rates)
    trend = float(np.polyfit(rates, v, 1)[0])
    return dict(strides=n, participants=participants, relax=temperature,
                learning_rates=rates.tolist(), values=v.tolist(), autodiff=g.tolist(),
                fd_min=float(fd.min()), fd_max=float(fd.max()), ad_min=float(g.min()),
                ad_max=float(g.max()), trend=trend, seconds=round(elapsed, 1),
                cpu_seconds=round(cpu, 1))


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m locad_jax.tools.bench_gradients", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--parts", default="timing,roughness")
    ap.add_argument("--strides", type=int, default=1000)
    ap.add_argument("--modes", default="forward,reverse")
    ap.add_argument("--entries", default="1,8", help="parameter counts to time (1 and/or 8)")
    ap.add_argument("--blocks", default="50,200", help="checkpoint blocks of the reverse mode")
    ap.add_argument("--lr", type=float, default=1.6e-4)
    ap.add_argument("--grid", type=int, default=11)
    ap.add_argument("--width", type=float, default=0.0625)
    ap.add_argument("--participants", default="1,8", help="population sizes of the roughness")
    ap.add_argument("--temperatures", default="0,0.01", help="Config.relax values (0: exact)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    jax.config.update("jax_enable_compilation_cache", False)   # compile times: compiled here
    out = {"timing": [], "roughness": []}
    parts = a.parts.split(",")
    if "timing" in parts:
        for k in (int(e) for e in a.entries.split(",")):
            names = ["learning_rate"] if k == 1 else list(EIGHT[:k])
            for mode in a.modes.split(","):
                for block in ([None] if mode == "forward" else [int(b) for b in a.blocks.split(",")]):
                    r = timing(a.strides, names, mode, block or D.DEFAULT_BLOCK)
                    out["timing"].append(r)
                    if not a.json:
                        print("timing", r, flush=True)
    if "roughness" in parts:
        for p in (int(x) for x in a.participants.split(",")):
            for t in (float(x) for x in a.temperatures.split(",")):
                r = roughness(a.strides, a.lr, a.grid, a.width, p, t)
                out["roughness"].append(r)
                if not a.json:
                    print("roughness", {k: v for k, v in r.items()
                                        if k not in ("learning_rates", "values", "autodiff")},
                          flush=True)
    out["max_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    if a.json:
        print(json.dumps(out, indent=1))
    return out


if __name__ == "__main__":
    main()
