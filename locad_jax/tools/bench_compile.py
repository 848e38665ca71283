"""Compile time of every experiment's programs: ``python -m locad_jax.tools.bench_compile``.

For each experiment (default: one per distinct compiled program, the first
of its kind in :data:`locad_jax.workflows.experiments.REGISTRY`; ``--all``: every
one), JAX's in-memory caches are cleared, the persistent compilation cache
is off, and one participant walks the experiment's whole protocol as
``locad run`` does (:func:`locad_jax.workflows.runner.run`). Printed per experiment:
the XLA compile time (sum of JAX's ``backend_compile`` events), the number of
programs compiled, the wall time of the whole run (compile included) and
whether the compile time is under ``--target`` seconds. ``--json``: a JSON
list instead. With the persistent cache (the command's default) a second
``locad run`` of the same experiment loads its programs instead.
"""

import argparse
import json
import os
import time

import jax

from ..model.config import Config
from ..population.inputs import check_run
from ..population.streams import participant_keys
from ..workflows import experiments, runner
from .bench import _COMPILE_S, device_info   # bench's listener collects XLA compile events


def program_kind(exp) -> tuple:
    """What decides an experiment's compiled program (static config, schedule shape, chunk)."""
    keys = participant_keys(0, 1)
    params, schedule = exp.population(keys)
    chunk = runner.chunk_size(exp.n_strides)
    _, _, cfg, _ = check_run(params, schedule, Config(n_strides=chunk, record=runner.TABLE_RECORDS,
                                                      **(exp.config or {})), 1)
    rem = exp.n_strides % chunk
    return (cfg.replace(n_strides=1, record_every=1), tuple(schedule.t.shape), chunk, rem,
            tuple(exp.records))


def representatives(names=None) -> list:
    """The experiments to time: the named ones, or the first of each program kind."""
    if names:
        return [experiments.get(n) for n in names]
    seen, out = set(), []
    for exp in experiments.REGISTRY.values():
        kind = program_kind(exp)
        if kind not in seen:
            seen.add(kind)
            out.append(exp)
    return out


def time_one(exp, target: float) -> dict:
    jax.clear_caches()
    _COMPILE_S.clear()
    t0 = time.perf_counter()
    runner.run(exp, 1, 0)        # returns host (numpy) records: the run has finished
    wall = time.perf_counter() - t0
    compile_s = sum(_COMPILE_S)
    return {"experiment": exp.name, "strides": exp.n_strides, "compile_s": round(compile_s, 2),
            "programs": len(_COMPILE_S), "wall_s": round(wall, 2),
            "under_target": compile_s < target}


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m locad_jax.tools.bench_compile",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("experiments", nargs="*", help="experiment names (default: one per program kind)")
    ap.add_argument("--all", action="store_true", help="every registered experiment")
    ap.add_argument("--target", type=float, default=20.0, help="compile-time target (s)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    jax.config.update("jax_enable_compilation_cache", False)
    try:
        exps = list(experiments.REGISTRY.values()) if a.all else representatives(a.experiments)
    except ValueError as e:   # an unknown experiment name: one line, exit 2
        ap.error(str(e).split("; known:")[0] + " (see `locad experiments`)")
    info = device_info()
    if not a.json:
        print(f"device {info['device_kind']} ({info['device_platform']}), {info['dtype']}, "
              f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}; {len(exps)} experiments",
              flush=True)
    rows = []
    for exp in exps:
        row = time_one(exp, a.target)
        rows.append(row)
        if not a.json:
            print(f"{row['experiment']:32s} compile {row['compile_s']:6.1f} s in "
                  f"{row['programs']} programs, run {row['wall_s']:6.1f} s"
                  f"{'' if row['under_target'] else '  over target'}", flush=True)
    if a.json:
        print(json.dumps([{**r, **info} for r in rows], indent=1))
    else:
        worst = max(rows, key=lambda r: r["compile_s"])
        print(f"slowest: {worst['experiment']} {worst['compile_s']} s; "
              f"{sum(r['under_target'] for r in rows)} of {len(rows)} under {a.target:g} s")
    return rows


if __name__ == "__main__":
    main()
