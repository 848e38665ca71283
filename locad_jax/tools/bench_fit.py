"""Time ``locad fit``'s optimisers: ``python -m locad_jax.tools.bench_fit``.

Observations: ``--participants`` synthetic participants of the classic split belt with
its baseline shortened to 30 s (the split at stride ~36), simulated at the defaults
(noise seed 0) and observed from stride 20 to ``--strides``. Fitted: the learning rate
and the energy-versus-symmetry weight ``lambda_energy`` (the follow-up work's grid), with
``--participants-model`` K model participants (seed 1), bounds learning rate 1e-5..1e-3,
``lambda_energy`` 0.5..0.99, by each ``--methods``: the grid (``--grid`` cells per
parameter), CMA-ES (``--generations``) and Adam (``--iterations``). Prints per method the
wall time (compilation included), the participant-strides simulated, the fitted values.
"""

import argparse
import time

from ..workflows import experiments, fitting, runner
from ..workflows import protocols as pr

BOUNDS = {"learning_rate": (1e-5, 1e-3), "lambda_energy": (0.5, 0.99)}


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m locad_jax.tools.bench_fit", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--strides", type=int, default=200)
    ap.add_argument("--participants", type=int, default=4)
    ap.add_argument("--participants-model", type=int, default=50)
    ap.add_argument("--grid", type=int, default=20)
    ap.add_argument("--generations", type=int, default=15)
    ap.add_argument("--iterations", type=int, default=40)
    ap.add_argument("--methods", default="grid,cmaes,gradient")
    args = ap.parse_args(argv)
    protocol = pr.Protocol([pr._P(30, pr.TIED, label="baseline"),
                            pr._P(3600, pr.FAST, pr.SLOW, "adaptation")])
    exp = experiments.get("classic-split-belt")._replace(
        protocol=protocol, n_strides=args.strides, name="classic-split-belt-short-baseline")
    table = runner.run(exp, args.participants, 0, args.strides).table(protocol)
    obs = fitting.check_observed(table[table.stride >= 20][
        ["participant", "stride", "step_length_asymmetry"]])
    U = 1 + args.participants
    print(f"fit {', '.join(BOUNDS)} to {args.participants} participants x "
          f"{args.strides} strides, K = {args.participants_model}")
    for method in args.methods.split(","):
        kw = {"grid": {"grid": args.grid}, "cmaes": {"iterations": args.generations},
              "gradient": {"iterations": args.iterations}}[method]
        t0 = time.perf_counter()
        res = fitting.fit(obs, exp, list(BOUNDS), seed=1, participants_model=args.participants_model,
                          starts=1, bounds=BOUNDS, method=method, bootstrap=0, **kw)
        wall = time.perf_counter() - t0
        info = res.info
        if method == "grid":
            sims = info["grid_points"]
        elif method == "cmaes":
            sims = info["evaluations_per_generation"] * args.generations
        else:
            sims = U * args.iterations          # one value-and-tangents evaluation per unit
        ps = sims * args.participants_model * args.strides
        print(f"  {method:8s}: {wall:7.1f} s, {sims} model curves x K x strides = {ps:,} "
              f"participant-strides ({ps / wall:,.0f}/s), group "
              + ", ".join(f"{k}={v:.4g}" for k, v in res.values.items()))


if __name__ == "__main__":
    main()
