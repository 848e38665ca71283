"""Kinematic task error (Fig. 8b-c) over its unstated choices: which kinematics, which
weights, the scale. The sweep of docs/beyond/rival-theories.md ("The Methods' state").

``python -m locad_jax.analysis.task_error [SEEDS...]`` prints one row per variant and seed
on the classic split-belt protocol, the columns of ``locad compare``
(:data:`locad_jax.workflows.compare.COLUMNS`) plus the energy rate's minimum and end
over the split.
"""

import sys
import warnings

import numpy as np

from locad_jax.workflows import compare, experiments as ex, runner
from locad_jax.workflows.summary import implausible_gait

_A = {"task_error.weight_speed": 1.0, "task_error.weight_length": 0.0,
      "task_error.weight_time": 0.0}
_B = {"task_error.weight_speed": 0.0, "task_error.weight_length": 1.0,
      "task_error.weight_time": 1.0}
_B_STANCE = {**_B, "task_error.weight_time": 0.0, "task_error.weight_stance_time": 1.0}
_ONLY = {c: {f"state_error.weight_{o}": float(o == c)
             for o in ("position", "belt_speed", "lab_speed", "integral")}
         for c in ("position", "belt_speed", "lab_speed", "integral")}

#: Variants: (label, experiment, settings).
VARIANTS = (
    [("state, equal weights, scale 1", "task-error-state", {})]
    + [(f"state, equal weights, scale {s:g}", "task-error-state", {"state_error.scale": s})
       for s in (0.3, 0.1)]
    + [(f"state, {c} only", "task-error-state", w) for c, w in _ONLY.items()]
    + [(f"a (mid-stance speed), scale {s:g}", "task-error-a", {**_A, "task_error.scale": s})
       for s in (10, 1, 0.3, 0.1)]
    + [(f"b (length + step time), scale {s:g}", "task-error-b", {**_B, "task_error.scale": s})
       for s in (10, 1, 0.3, 0.1)]
    + [(f"b with stance time (eq. 9), scale {s:g}", "task-error-b",
        {**_B_STANCE, "task_error.scale": s}) for s in (10, 1, 0.3, 0.1)]
)


def row(name, settings, participants=8, seed=0):
    """The compare measures (medians over participants) of ``name`` with ``settings``,
    plus the split's energy-rate minimum and end (medians of 50-stride windows)."""
    e = ex.get(name)
    e = e._replace(settings={**e.settings, **settings})
    res = runner.run(e, participants, seed)
    df = res.table(e.protocol)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        m = {k: float(np.nanmedian(v)) for k, v in compare.measures(df, e.protocol).items()}
    split = df[df.phase == "adaptation"].groupby("stride").energy_rate.median().to_numpy()[10:]
    windows = split[:len(split) // 50 * 50].reshape(-1, 50).mean(axis=1)
    return {"falls": int(res.fallen.sum()), "implausible": int(implausible_gait(df).sum()),
            **m, "energy_min": float(windows.min()), "energy_end": float(windows[-1])}


def main(argv):
    import pandas as pd

    seeds = [int(a) for a in argv] or [0]
    rows = []
    for label, name, settings in VARIANTS:
        for seed in seeds:
            rows.append({"variant": label, "seed": seed, **row(name, settings, seed=seed)})
            print(rows[-1], flush=True)
    cols = ["variant", "seed", "falls", "implausible", "initial_transient", "final_asymmetry",
            "after_effect", "energy_change", "energy_monotonicity", "energy_min", "energy_end"]
    print(pd.DataFrame(rows)[cols].to_string(float_format=lambda x: f"{x:.4f}"))


if __name__ == "__main__":
    main(sys.argv[1:])
