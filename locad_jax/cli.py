"""The ``locad`` command: list experiments and run them for a population.

    locad experiments
    locad run EXPERIMENT [--participants N] [--seed S] [--strides N]
              [--set NAME=VALUE ...] [--out DIR]
"""

import argparse
import datetime
import math
import os
import sys
import time

import jax
import numpy as np

from . import __version__, experiments, halfstep, plots, writing
from .params import Config, flat_params, validate_params
from .simulate import init_population_carry, participant_keys, simulate_population
from .table import TABLE_RECORDS, population_table


def _parse_sets(items):
    out = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"--set {item!r}: expected NAME=VALUE")
        name, value = item.split("=", 1)
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise ValueError(f"--set {name}: value {value!r} is not a number") from None
    return out


def _chunk(n: int, target: int = 500) -> int:
    """Largest divisor of n not above target (so every chunk compiles once)."""
    best = max((d for d in range(1, min(n, target) + 1) if n % d == 0), default=n)
    return best if best >= min(n, 50) else min(n, target)


def run_experiment(exp, participants, seed, n_strides, overrides, progress=True):
    """Simulate ``exp`` for a population; returns (SimResult-like records, strides, wall s)."""
    params = exp.params(**overrides)
    validate_params(params)
    schedule = exp.protocol.schedule()
    has_exo = bool(params.exo.magnitude != 0)
    quad = halfstep.Quadrature(segments=halfstep.segments_for(schedule, has_exo), exo=has_exo)
    chunk = _chunk(n_strides)
    keys = participant_keys(seed, participants)
    carry = init_population_carry(schedule, Config(n_strides=chunk, quad=quad), participants)
    recs, strides = [], []
    t0 = time.perf_counter()
    from tqdm import tqdm
    bar = tqdm(total=n_strides, unit="stride", disable=not progress, leave=False)
    done = 0
    while done < n_strides:
        n = min(chunk, n_strides - done)
        cfg = Config(n_strides=n, quad=quad, record=TABLE_RECORDS)
        res = simulate_population(keys, params, schedule, cfg, carry=carry)
        carry = res.carry
        recs.append(jax.device_get(res.records))
        strides.append(np.asarray(res.stride[0]))
        done += n
        bar.update(n)
    bar.close()
    records = {k: np.concatenate([r[k] for r in recs], axis=1) for k in recs[0]}
    return params, records, np.concatenate(strides), time.perf_counter() - t0, carry


def _summary(exp, df, wall, participants, n_strides):
    falls = int(df.groupby("participant")["fallen"].any().sum())
    lines = [f"{exp.name} ({exp.alias}, {exp.figure}): {participants} participants x "
             f"{n_strides} strides in {wall:.1f} s, falls: {falls}"]
    med = df.groupby("stride")[["step_length_asymmetry", "metabolic_rate_calorimetry"]].median()
    phases = df.groupby("stride")["phase"].first()
    for label in dict.fromkeys(phases):
        idx = phases.index[phases == label]
        if label == "ramp" or len(idx) == 0:
            continue
        first = med.loc[idx[:5], "step_length_asymmetry"].mean()
        last = med.loc[idx[-50:], "step_length_asymmetry"].mean()
        lines.append(f"  {label:>16}: step length asymmetry first 5 strides {first:+.3f}, "
                     f"last 50 strides {last:+.3f}")
    return "\n".join(lines)


def cmd_run(args):
    exp = experiments.get(args.experiment)
    overrides = _parse_sets(args.set)
    n_strides = args.strides or exp.n_strides
    if args.participants < 1:
        raise ValueError(f"--participants={args.participants}: must be >= 1")
    params, records, strides, wall, _ = run_experiment(
        exp, args.participants, args.seed, n_strides, overrides, progress=not args.quiet)
    df = population_table(records, strides, exp.protocol, exp.protocol.leg_length)
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    out = args.out or os.path.join("runs", f"{exp.name}-{stamp}")
    writing.write_parquet(df, os.path.join(out, "strides.parquet"))
    fig_path = os.path.join(out, f"{exp.name}.png")
    plots.save_panels(df, exp, fig_path)
    falls = df.groupby("participant")["fallen"].any()
    writing.write_json({
        "experiment": exp.name, "alias": exp.alias, "figure": exp.figure,
        "settings": {k: float(np.asarray(v)) for k, v in flat_params(params).items()},
        "seed": args.seed, "participants": args.participants, "strides": n_strides,
        "version": __version__, "wall_s": wall, "falls": int(falls.sum()),
        "fallen_participants": [int(i) for i in falls.index[falls]],
    }, os.path.join(out, "run.json"))
    print(_summary(exp, df, wall, args.participants, n_strides))
    print(f"wrote {out}/strides.parquet, run.json, {os.path.basename(fig_path)}")


def cmd_experiments(args):
    for e in experiments.REGISTRY.values():
        print(f"{e.name:34s} {e.figure:20s} {e.description}  [alias {e.alias}]")


def main(argv=None):
    ap = argparse.ArgumentParser(prog="locad", description="LocAd locomotor adaptation simulator")
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("experiments", help="list the experiments").set_defaults(fn=cmd_experiments)
    r = sub.add_parser("run", help="simulate an experiment for a population")
    r.add_argument("experiment")
    r.add_argument("--participants", type=int, default=8)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--strides", type=int, default=None, help="default: the experiment's")
    r.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="change a parameter (e.g. learning_rate=2e-4); repeatable")
    r.add_argument("--out", default=None)
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(fn=cmd_run)
    args = ap.parse_args(argv)
    try:
        args.fn(args)
    except ValueError as err:
        print(f"locad: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
