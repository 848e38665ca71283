"""Benchmark: participant-strides per second of the full model (float64).

Runs the classic split-belt protocol (learner, memory, knots: everything on)
for populations of several sizes and prints, per size, the compile time,
the run time after compilation (best and median of ``--repeats`` runs: a
shared 2-core machine varies by up to ~25% from run to run), the
throughput at the best time and the process's peak resident memory.
``--json`` ends the output with a JSON list.

    python -m locad_jax.bench [--sizes 1 64 256 1024] [--strides 3950] [--repeats 3] [--json]
    python -m locad_jax.bench --sizes 10000 --strides 4000 --record J --every 10 --repeats 1
"""

import argparse
import json
import platform
import resource
import statistics
import time

import jax

from .config import Config
from .params import Params
from .protocols import CLASSIC_SPLIT_BELT
from .simulation import participant_keys, simulate_population


_COMPILE_S = []


def _on_event(event: str, duration: float, **kwargs):
    if event.endswith("backend_compile_duration"):
        _COMPILE_S.append(duration)


jax.monitoring.register_event_duration_secs_listener(_on_event)


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run(sizes, n_strides: int, repeats: int = 3,
        record=("J", "theta_end", "stance_time", "fallen"), every: int = 1):
    schedule = CLASSIC_SPLIT_BELT.schedule()
    config = Config(n_strides=n_strides, record=record, record_every=every)
    rows = []
    for n in sizes:
        keys = participant_keys(0, n)
        _COMPILE_S.clear()
        jax.block_until_ready(simulate_population(keys, Params(), schedule, config))
        compile_s = sum(_COMPILE_S)
        walls = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            res = jax.block_until_ready(simulate_population(keys, Params(), schedule, config))
            walls.append(time.perf_counter() - t0)
        wall = min(walls)
        rows.append({
            "participants": n, "strides": n_strides, "run_s": wall,
            "run_s_median": statistics.median(walls), "repeats": repeats,
            "compile_s": compile_s,
            "participant_strides_per_s": n * n_strides / wall,
            "peak_rss_mb": _peak_rss_mb(), "falls": int(res.fallen.sum()),
            "device": jax.devices()[0].device_kind, "platform": platform.machine(),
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
    args = ap.parse_args(argv)
    print(f"classic split belt, {args.strides} strides, float64, "
          f"{jax.devices()[0].device_kind} ({jax.device_count()} device)")
    print(f"{'participants':>12} {'compile s':>10} {'best s':>8} {'median s':>9} "
          f"{'part-strides/s':>15} {'peak MB':>8}")
    rows = run(args.sizes, args.strides, args.repeats, tuple(args.record), args.every)
    for r in rows:
        print(f"{r['participants']:>12} {r['compile_s']:>10.1f} {r['run_s']:>8.2f} "
              f"{r['run_s_median']:>9.2f} {r['participant_strides_per_s']:>15,.0f} "
              f"{r['peak_rss_mb']:>8.0f}")
    if args.json:
        print(json.dumps(rows))


if __name__ == "__main__":
    main()
