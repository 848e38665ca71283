"""Regenerate docs/beyond/explicit-feedback.png and the numbers of explicit-feedback.md.

    python docs/beyond/explicit_feedback_figure.py [PARTICIPANTS] [SWEEP_PARTICIPANTS]

Runs explicit-feedback-0/1/2 (16 participants, seed 0) for the figure and the
claims, and the gain sweep (8 participants) of the notes; prints Markdown tables.
"""

import os
import sys

from locad_jax.workflows import experiments as ex
from locad_jax.workflows import runner
from locad_jax.analysis import explicit_feedback as ef

P = int(sys.argv[1]) if len(sys.argv) > 1 else 16
PS = int(sys.argv[2]) if len(sys.argv) > 2 else 8
HERE = os.path.dirname(os.path.abspath(__file__))


def markdown(df):
    cols = list(df.columns)
    fmt = lambda v: f"{v:.4g}" if isinstance(v, float) else str(v)
    body = ["| " + " | ".join(fmt(v) for v in r) + " |" for r in df.itertuples(index=False)]
    return "\n".join(["| " + " | ".join(cols) + " |", "|---" * len(cols) + "|"] + body)


def table(name, gain, participants):
    e = ex.get(name)
    over = {} if gain is None else {"explicit.gain": gain}
    return runner.run(e, participants, 0, overrides=over).table(e.protocol)


e1, e2 = ex.get("explicit-feedback-1"), ex.get("explicit-feedback-2")
d0, d1, d2 = (table(n, None, P) for n in ("explicit-feedback-0", "explicit-feedback-1",
                                          "explicit-feedback-2"))
a1, b1 = ef.window_s(e1.protocol)
a2, b2 = ef.window_s(e2.protocol)
ef.figure([(f"protocol 1: feedback in adaptation (gain {ex.EXPLICIT_GAIN:g})", d1, d0,
            e1.protocol, (a1 - 240, b1 + 420)),
           (f"protocol 2: feedback in de-adaptation (gain {ex.EXPLICIT_GAIN:g})", d2, d0,
            e2.protocol, (a2 - 120, b2 + 360))],
          os.path.join(HERE, "explicit-feedback.png"),
          f"explicit feedback (Fig. 10c-d): {P} participants, seed 0")
for name, d in (("explicit-feedback-1", d1), ("explicit-feedback-2", d2)):
    print(f"\n{name}, gain {ex.EXPLICIT_GAIN:g}, {P} participants, falls "
          f"{int(d.groupby('participant').fallen.any().sum())}\n")
    print(markdown(ef.summary(d, d0, ex.get(name).protocol)))
s0 = table("explicit-feedback-0", None, PS)
for name in ("explicit-feedback-1", "explicit-feedback-2"):
    rows = []
    for g in (0.1, 0.2, 0.4):
        s = ef.summary(table(name, g, PS), s0, ex.get(name).protocol).set_index("stretch")
        rows.append((g, *s.closer.round(4)))
    print(f"\nsweep {name}, {PS} participants: 'closer' (|SLA_0| - |SLA|) per stretch\n")
    print("| gain | " + " | ".join(s.index) + " |")
    print("|---" * (len(s.index) + 1) + "|")
    for r in rows:
        print("| " + " | ".join(f"{x:g}" for x in r) + " |")
