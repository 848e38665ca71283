"""Benchmark: participant-strides per second of the full model (float64).

Runs the classic split-belt protocol (learner, memory, knots: everything on)
for populations of several sizes and prints, per size, the compile time,
the run time after compilation (best and median of ``--repeats`` runs: a
shared 2-core machine varies by up to ~25% from run to run), the
throughput at the best time and the process's peak resident memory.
``--json`` ends the output with a JSON list. Each figure comes with its
ratio to the authors' release under GNU Octave (:data:`RELEASE_S_PER_STRIDE`
per stride for one participant): the speed-up factor. The device (kind,
platform, count) and the float type are printed and in every JSON row. JAX's persistent
compilation cache is off here, so the compile time is a compilation's.

One participant runs through :func:`locad_jax.population.simulation.simulate` (what one
participant's run is), larger sizes through ``simulate_population``. On a CPU
the population is split over one host device per core (``--devices``,
default: the cores this process may use; :func:`locad_jax.population.simulation.row_sharding`),
so that every core runs its own rows; ``--devices 1`` gives the one-device
figures. (Unless ``XLA_FLAGS`` already sets
``--xla_force_host_platform_device_count``, which is then left alone.)

    python -m locad_jax.tools.bench [--sizes 1 64 256 1024] [--strides 3950] [--repeats 3] [--json]
    python -m locad_jax.tools.bench --sizes 10000 --strides 4000 --record J --every 10 --repeats 1
"""

import argparse
import json
import platform
import resource
import statistics
import time

import jax

from ..model.config import Config
from ..model.params import Params
from ..numerics import compiler
from ..population.simulation import simulate, simulate_population
from ..population.streams import participant_keys
from ..workflows.protocols import CLASSIC_SPLIT_BELT


#: The authors' release under GNU Octave: seconds per stride for one participant (measured).
RELEASE_S_PER_STRIDE = 0.62

_COMPILE_S = []


def _on_event(event: str, duration: float, **kwargs):
    if event.endswith("backend_compile_duration"):
        _COMPILE_S.append(duration)


jax.monitoring.register_event_duration_secs_listener(_on_event)


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def device_info() -> dict:
    """The device the benchmark runs on: kind, platform, count; and the float type."""
    d = jax.devices()[0]
    return {"device_kind": d.device_kind, "device_platform": d.platform,
            "device_count": jax.device_count(), "local_device_count": jax.local_device_count(),
            "dtype": "float64" if jax.config.jax_enable_x64 else "float32"}


def speedup(participant_strides_per_s: float) -> float:
    """Throughput as a multiple of the release's (1 / RELEASE_S_PER_STRIDE)."""
    return participant_strides_per_s * RELEASE_S_PER_STRIDE


def run(sizes, n_strides: int, repeats: int = 3,
        record=("J", "theta_end", "stance_time", "fallen"), every: int = 1):
    schedule = CLASSIC_SPLIT_BELT.schedule()
    config = Config(n_strides=n_strides, record=record, record_every=every)
    rows = []
    for n in sizes:
        keys = participant_keys(0, n)

        def once():
            if n == 1:
                return simulate(keys[0], Params(), schedule, config)
            return simulate_population(keys, Params(), schedule, config)

        _COMPILE_S.clear()
        jax.block_until_ready(once())
        compile_s = sum(_COMPILE_S)
        walls = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            res = jax.block_until_ready(once())
            walls.append(time.perf_counter() - t0)
        wall = min(walls)
        rows.append({
            "participants": n, "strides": n_strides, "run_s": wall,
            "run_s_median": statistics.median(walls), "repeats": repeats,
            "compile_s": compile_s,
            "participant_strides_per_s": n * n_strides / wall,
            "speedup_vs_release": speedup(n * n_strides / wall),
            "release_s_per_stride": RELEASE_S_PER_STRIDE,
            "peak_rss_mb": _peak_rss_mb(), "falls": int(res.fallen.sum()),
            "device": jax.devices()[0].device_kind, "platform": platform.machine(),
            **device_info(),
        })
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 256, 1024])
    ap.add_argument("--strides", type=int, default=3950)
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per size (best is reported)")
    ap.add_argument("--record", nargs="+", default=["J", "theta_end", "stance_time", "fallen"],
                    help="records kept (fewer: less memory)")
    ap.add_argument("--every", type=int, default=1, help="keep every k-th stride")
    ap.add_argument("--json", action="store_true", help="end with a JSON list of the rows")
    ap.add_argument("--devices", type=int, default=None,
                    help="CPU devices to split a population over (default: one per core)")
    args = ap.parse_args(argv)
    jax.config.update("jax_enable_compilation_cache", False)   # compile times: compiled here
    try:
        compiler.use_cpu_devices(args.devices)
    except ValueError as err:
        ap.error(str(err))
    info = device_info()
    print(f"classic split belt, {args.strides} strides, {info['dtype']}, "
          f"{info['device_kind']} ({info['device_platform']}, {info['device_count']} "
          f"device{'s' if info['device_count'] > 1 else ''}); x release: throughput over the "
          f"release's 1 / {RELEASE_S_PER_STRIDE} s per stride per participant")
    print(f"{'participants':>12} {'compile s':>10} {'best s':>8} {'median s':>9} "
          f"{'part-strides/s':>15} {'x release':>10} {'peak MB':>8}")
    rows = run(args.sizes, args.strides, args.repeats, tuple(args.record), args.every)
    for r in rows:
        print(f"{r['participants']:>12} {r['compile_s']:>10.1f} {r['run_s']:>8.2f} "
              f"{r['run_s_median']:>9.2f} {r['participant_strides_per_s']:>15,.0f} "
              f"{r['speedup_vs_release']:>10,.0f} {r['peak_rss_mb']:>8.0f}")
    if args.json:
        print(json.dumps(rows))


if __name__ == "__main__":
    main()
