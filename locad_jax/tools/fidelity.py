"""Errors against every golden file of the release, at float64 or float32.

    python -m locad_jax.tools.fidelity [--dtype float32] [--reference DIR] [--json]

Replays ``onestep.csv`` (per kind of case) and every ``learning/NAME/`` case
of the reference data (``$LOCAD_REFERENCE_DIR``, else ``../shared/reference``)
as ``tests/test_golden_onestep.py`` and ``tests/test_golden_learning.py`` do,
and prints per golden file the worst absolute error, the column where it
occurs, the tests' tolerance for that column, and the worst error as a
multiple of its tolerance (``x tol``; <= 1 passes). The tolerances are the
tests' (float64) ones (:mod:`locad_jax.tools.tolerances`); float32 is
measured against them, not given its own.

``--dtype float32`` runs the model with JAX's 64-bit mode off (the same as
``LOCAD_JAX_NO_X64=1`` with a process that never enables it); it must be
chosen before JAX is imported, so it works from the command line (or a fresh
process), not after the package has already computed something in float64.
"""

import argparse
import json
import os
import sys

from . import tolerances   # reference (JAX) is imported after the precision is chosen


def _worst(errs: dict, tols: dict) -> dict:
    col = max(errs, key=lambda c: errs[c] / tols[c])
    return {"column": col, "error": errs[col], "tolerance": tols[col],
            "x_tol": errs[col] / tols[col], "worst_abs_error": max(errs.values())}


def measure(ref_dir: str) -> list:
    """One row per golden file (onestep kinds, learning cases): worst error and tolerance."""
    import numpy as np
    import pandas as pd

    from . import reference

    rows = []
    path = os.path.join(ref_dir, "onestep.csv")
    exp = pd.read_csv(path)
    ours = reference.replay_onestep(path)
    cols = list(reference.ONESTEP_OUTPUTS)
    for kind, tol in tolerances.ONESTEP.items():
        sel = (exp["kind"] == kind) & ~exp["fallen"]
        err = (ours.loc[sel, cols].astype(float) - exp.loc[sel, cols]).abs().max()
        row = _worst({c: float(err[c]) for c in cols}, dict.fromkeys(cols, tol))
        mism = int((ours.loc[exp.kind == kind, "fallen"].to_numpy()
                    != exp.loc[exp.kind == kind, "fallen"].to_numpy()).sum())
        rows.append({"file": f"onestep.csv ({kind})", **row, "fall_mismatches": mism})
    ldir = os.path.join(ref_dir, "learning")
    for name in sorted(os.listdir(ldir)):
        exp = pd.read_csv(os.path.join(ldir, name, "expected.csv"))
        ours = reference.replay_learning(os.path.join(ldir, name))
        tol = tolerances.learning(name)
        errs = {c: float(np.nanmax(np.abs(ours[c].to_numpy(float) - exp[c].to_numpy(float))))
                for c in tol}
        row = _worst(errs, tol)
        rows.append({"file": f"learning/{name}/expected.csv", **row, "fall_mismatches": 0})
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dtype", choices=("float64", "float32"), default="float64")
    ap.add_argument("--reference", help="reference data folder (default: $LOCAD_REFERENCE_DIR, "
                                        "else ../shared/reference)")
    ap.add_argument("--json", action="store_true", help="end with a JSON list of the rows")
    args = ap.parse_args(argv)
    x64 = args.dtype == "float64"
    if "jax" in sys.modules:
        import jax

        if jax.config.jax_enable_x64 != x64:
            raise SystemExit(f"--dtype {args.dtype}: JAX is already imported with the other "
                             "precision; run this in a fresh process")
    else:
        os.environ["JAX_ENABLE_X64"] = "1" if x64 else "0"
    import warnings

    warnings.filterwarnings("ignore", message="Explicitly requested dtype")
    from . import reference

    ref = args.reference or reference.reference_dir()
    rows = measure(ref)
    print(f"errors against the release's golden files, {args.dtype} "
          f"(tolerances: the golden tests', float64)")
    print(f"{'golden file':38s} {'worst column':>14s} {'error':>10s} {'tolerance':>10s} "
          f"{'x tol':>9s} {'max abs err':>11s} {'falls differ':>12s}")
    for r in rows:
        print(f"{r['file']:38s} {r['column']:>14s} {r['error']:>10.2e} {r['tolerance']:>10.2g} "
              f"{r['x_tol']:>9.3g} {r['worst_abs_error']:>11.2e} {r['fall_mismatches']:>12d}")
    if args.json:
        print(json.dumps(rows))


if __name__ == "__main__":
    main()
