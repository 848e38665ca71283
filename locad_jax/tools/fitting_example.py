"""The small synthetic dataset of docs/FITTING.md's worked example, in each format labs
record: simulated by the model at a known truth, shipped with the package.

    python -m locad_jax.tools.fitting_example DIR     copy the shipped files into DIR
    python -m locad_jax.tools.fitting_example --write  simulate them afresh into the package

Four participants walk two split-belt protocols of this module (:data:`EXPERIMENTS`, TOML
files: 30 s tied at 1.1 m/s, a 10 s ramp, then 7 min split at 1.5/0.75 m/s, or 1.35/0.9
m/s) at the
truth :data:`TRUTH` (the learning rate of ``learning-rate-lower``; the TOML files keep
the default learning rate, 3x higher, so a fit starts away from the truth), noise seed
:data:`SEED`. Strides before :data:`FIRST_RECORDED` (the walker settling from its
initial condition) are not in any file. The files (:data:`FILES`):

* ``windows.csv``: windows around the transitions, aligned to a phase (``phase``,
  ``phase_stride``, negative from the phase's end), step lengths per leg in metres
  (``step_length_left``, ``step_length_right``; the right leg on the fast belt,
  ``fast_leg``): the last 10 baseline strides, the first 60 and last 30 of adaptation;
* ``wide.csv``: one row per participant (``subject``, the condition ``belts``, a count
  ``num_strides``: recordings of different lengths), the step length asymmetry of
  stride k in ``stride<k>``, blank before :data:`FIRST_RECORDED` and past the count;
* ``energy.csv``: the metabolic rate's percent change from the split's onset, sampled
  at 1 Hz (``time_s``), as calorimetry sees it (the model's 44 s lag);
* ``conditions.csv``: both protocols (``condition`` ``wide`` / ``narrow``, the
  experiments ``example-split.toml`` / ``example-split-narrow.toml``), per ``stride``;
* ``truth.json``: what generated them.

Energies and lengths are the model's own, with no measurement noise added: the
participants' exploration is the noise.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys

import numpy as np

#: Folder of the shipped files (package data).
DATA = os.path.join(os.path.dirname(__file__), "fitting_example_data")
#: The generating parameters (the ``learning-rate-lower`` experiment's learning rate).
TRUTH = {"learning_rate": 4e-5}
#: Noise seed of the simulated participants (a fit uses another).
SEED = 7
#: Participants per condition.
PARTICIPANTS = 4
#: Strides simulated per protocol.
STRIDES = 400
#: The first stride any file holds (the walker settles from its initial condition).
FIRST_RECORDED = 20
#: Recorded strides per participant in ``wide.csv`` (from stride 0, blank-padded).
WIDE_COUNTS = (400, 390, 370, 350)
#: Windows of ``windows.csv``: per phase, the first strides and the last ones kept.
WINDOWS = {"baseline": (0, 10), "adaptation": (60, 30)}

_TOML = '''\
name = "{name}"
description = "30 s tied at 1.1 m/s, a 10 s ramp, 7 min split at {fast}/{slow} m/s (docs/FITTING.md)"
strides = {strides}
speeds_in = "m/s"
leg_length = 0.95

[[phase]]
seconds = 30
v1 = 1.1
label = "baseline"

[[phase]]
minutes = 7
v1 = {fast}
v2 = {slow}
label = "adaptation"
'''

#: The protocols as TOML experiment files: ``{file: (condition, fast m/s, slow m/s)}``.
EXPERIMENTS = {"example-split.toml": ("wide", 1.5, 0.75),
               "example-split-narrow.toml": ("narrow", 1.35, 0.9)}
#: The dataset's files.
FILES = ("windows.csv", "wide.csv", "energy.csv", "conditions.csv", "truth.json",
         *EXPERIMENTS)


def experiment_toml(file: str) -> str:
    """The TOML text of one of :data:`EXPERIMENTS`."""
    _, fast, slow = EXPERIMENTS[file]
    return _TOML.format(name=file[:-5], fast=fast, slow=slow, strides=STRIDES)


def copy_to(out: str) -> dict:
    """Copy the shipped files into ``out`` (created); ``{file: path}``."""
    os.makedirs(out, exist_ok=True)
    paths = {}
    for f in FILES:
        paths[f] = os.path.join(out, f)
        shutil.copyfile(os.path.join(DATA, f), paths[f])
    return paths


def simulate(out: str) -> dict:
    """Simulate the dataset into ``out``; ``{file: path}``. Deterministic (seed
    :data:`SEED`)."""
    import pandas as pd

    from ..workflows import experiments, runner, writing

    os.makedirs(out, exist_ok=True)
    tables = {}
    for file in EXPERIMENTS:
        with open(os.path.join(out, file), "w") as f:
            f.write(experiment_toml(file))
        exp = experiments.find(os.path.join(out, file))
        truth = exp._replace(settings={**exp.settings, **TRUTH})
        t = runner.run(truth, PARTICIPANTS, SEED, STRIDES).table(truth.protocol)
        t["participant"] = [f"P{p + 1:02d}" for p in t.participant]
        tables[EXPERIMENTS[file][0]] = (exp, t)
    exp, t = tables["wide"]
    L = exp.protocol.leg_length
    t = t[t.stride >= FIRST_RECORDED].copy()

    by = t.groupby(["participant", "phase"])
    first = by.cumcount()
    from_end = first - by.stride.transform("size")
    keep = np.zeros(len(t), bool)
    for phase, (head, tail) in WINDOWS.items():
        keep |= (t.phase == phase).to_numpy() & ((first < head) | (from_end >= -tail)).to_numpy()
    w = t[keep]
    # belt 1 (v1) is the fast belt; the table's even steps land on it (its fast leg: right)
    windows = pd.DataFrame({"participant": w.participant, "phase": w.phase,
                            "phase_stride": np.where(from_end[keep] >= -WINDOWS[
                                "adaptation"][1], from_end[keep], first[keep]),
                            "step_length_left": (w.step_length_odd * L).round(6),
                            "step_length_right": (w.step_length_even * L).round(6),
                            "fast_leg": "right"})

    full = tables["wide"][1]
    rows = []
    for (p, g), n in zip(full.groupby("participant"), WIDE_COUNTS):
        sla = g.sort_values("stride").step_length_asymmetry.to_numpy()
        cells = {f"stride{k}": (round(float(sla[k]), 8) if FIRST_RECORDED <= k < n else None)
                 for k in range(STRIDES)}
        rows.append({"subject": p, "belts": "1.5/0.75 m/s", "num_strides": n, **cells})
    wide = pd.DataFrame(rows)

    onset = int(full[full.phase == "adaptation"].stride.min())
    energy = energy_course(full, onset).round({"energy_percent_change": 5})

    conditions = pd.concat(
        [tt[tt.stride >= FIRST_RECORDED][["participant", "stride", "step_length_asymmetry"]]
         .assign(condition=label, step_length_asymmetry=lambda d: d.step_length_asymmetry
                 .round(8)) for label, (_, tt) in tables.items()], ignore_index=True)

    paths = {f: os.path.join(out, f) for f in FILES}
    for name, df in (("windows.csv", windows), ("wide.csv", wide), ("energy.csv", energy),
                     ("conditions.csv", conditions)):
        writing.write_csv(df, paths[name])
    writing.write_json({
        "truth": TRUTH, "seed": SEED, "participants": PARTICIPANTS, "strides": STRIDES,
        "first_recorded_stride": FIRST_RECORDED, "split_stride": onset,
        "experiments": {f: {"condition": c, "fast_m_s": fa, "slow_m_s": sl}
                        for f, (c, fa, sl) in EXPERIMENTS.items()},
        "windows": {k: {"first": a, "last": b} for k, (a, b) in WINDOWS.items()},
        "wide_counts": list(WIDE_COUNTS), "fast_leg": "right",
        "command": "python -m locad_jax.tools.fitting_example --write"}, paths["truth.json"])
    return paths


def energy_course(table, onset: int, first: int = FIRST_RECORDED, end_s: float | None = None):
    """The 1 Hz energy table calorimetry would record from a run's per-stride ``table``:
    per participant, ``time_s`` on whole seconds from stride ``first``'s start to the end
    of its last stride (or ``end_s``), ``energy_percent_change`` the calorimetry-lagged
    metabolic rate of the stride under way, in percent of its value at stride ``onset``."""
    import pandas as pd

    out = []
    for p, g in table.groupby("participant"):
        g = g.sort_values("stride")
        rate = g.metabolic_rate_calorimetry.to_numpy()
        t0, period = g.time_s.to_numpy(), g.stride_period.to_numpy()
        end = t0[-1] + period[-1]
        times = np.arange(np.ceil(t0[first]), end if end_s is None else min(end_s, end))
        k = np.searchsorted(t0, times, side="right") - 1
        out.append(pd.DataFrame({"participant": p, "time_s": times,
                                 "energy_percent_change": 100 * (rate[k] / rate[onset] - 1)}))
    return pd.concat(out, ignore_index=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m locad_jax.tools.fitting_example",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("out", nargs="?", help="copy the shipped files into this folder")
    ap.add_argument("--write", action="store_true",
                    help="simulate the files afresh into the package's folder")
    args = ap.parse_args(argv)
    if args.write == bool(args.out):
        ap.error("give a folder to copy into, or --write")
    paths = simulate(DATA) if args.write else copy_to(args.out)
    print("\n".join(paths.values()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
