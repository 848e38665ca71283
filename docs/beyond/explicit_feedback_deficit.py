"""The implicit learner's deficit under explicit feedback (paper Fig. 10; issue: "without
degrading the implicit learner's performance"), by gain, window start and reading.

    python docs/beyond/explicit_feedback_deficit.py [--participants 8]

Protocol 1's belts (the classic split), feedback on for 5 min starting ``start`` s after
the belts reach the split speeds; protocol 0 (no feedback, the same participants) as the
reference. Prints one Markdown row per (reading, gain, start) with the medians of
:func:`locad_jax.analysis.explicit_feedback.implicit_summary`.
"""

import argparse

import jax

jax.config.update("jax_enable_x64", True)

from locad_jax.analysis import explicit_feedback as ef  # noqa: E402
from locad_jax.workflows import experiments as ex, runner  # noqa: E402
from locad_jax.workflows import protocols as pr  # noqa: E402

WINDOW_S = 300.0
STARTS_S = (0.0, 30.0, 120.0, 300.0)
GAINS = (0.1, 0.2, 0.4)
READINGS = {0.0: "own output (paper)", 1.0: "command walked"}


def protocol(start: float) -> pr.Protocol:
    """Classic split belt; feedback for WINDOW_S from ``start`` s after the split begins."""
    head = [pr.Phase(540, pr.TIED, pr.TIED, "baseline"), pr.Phase(50, pr.TIED, pr.TIED, "baseline")]
    if start > 0:
        head.append(pr.Phase(start, pr.FAST, pr.SLOW, "adaptation"))
    return pr.Protocol(head + [
        pr.Phase(WINDOW_S, pr.FAST, pr.SLOW, ex.EXPLICIT_LABEL, ramp_s=0.0 if start > 0 else None),
        pr.Phase(600, pr.FAST, pr.SLOW, "adaptation after feedback", ramp_s=0.0)])


def strides_for(p: pr.Protocol) -> int:
    """Strides through the window's end plus 30 s (about 1.1 s per stride)."""
    _, b = ef.window_s(p)
    return int((b + 30.0) / 1.0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--participants", type=int, default=8)
    args = ap.parse_args()
    P = args.participants
    n_max = max(strides_for(protocol(s)) for s in STARTS_S)
    ref_exp = ex.get("explicit-feedback-0")
    ref = runner.run(ref_exp, P, 0, n_max).table(ref_exp.protocol)
    print("| learner records | gain | window start after split (s) | progress with feedback "
          "(per 1000 strides) | progress protocol 0 | ratio | implicit deficit at window end "
          "| p (deficit > 0) |")
    print("|---|---|---|---|---|---|---|---|")
    for sees, reading in READINGS.items():
        for gain in GAINS:
            for start in STARTS_S:
                p = protocol(start)
                e = ex.Experiment("deficit", "", "Fig. 10", "", p, strides_for(p),
                                  {"explicit.gain": gain, "explicit.learner_sees": sees},
                                  config={"commands": ("explicit",)})
                df = runner.run(e, P, 0).table(p)
                s = ef.implicit_summary(df, ref, p)
                print(f"| {reading} | {gain:g} | {start:g} | {1000 * s['progress_with']:+.4f} | "
                      f"{1000 * s['progress_0']:+.4f} | {s['progress_ratio']:.2f} | "
                      f"{s['deficit']:+.4f} | {s['deficit_p']:.2g} |", flush=True)


if __name__ == "__main__":
    main()
