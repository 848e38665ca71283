"""The stride's own records: what the plant and the stride record at every stride.

The components' records are declared by the components
(:class:`~locad_jax.model.component.Record`); :func:`declared` lists both,
which is what ``Config.record`` may name and what the table's columns and
``docs/COLUMNS.md`` are made from.
"""

from . import registry
from .component import Column, Record

_T = "time unit sqrt(L/g)"
_P = ["odd step: nominal end-of-stance leg angle theta_end", "odd step: nominal mid-stance "
      "angular speed omega", "odd step: nominal push-off impulse P", "even step: nominal "
      "end-of-stance leg angle theta_end", "even step: nominal mid-stance angular speed omega",
      "even step: nominal push-off impulse P", "even step: nominal mid-stance foot position y_n",
      "even step: nominal station-keeping integral S_n"]
_STEPS = "(odd step, even step)"

#: Records of the stride itself (its times, states, controllers, cost and the plant's outputs).
STRIDE = (
    Record("t_start", (), _T, "time at the stride's start (mid-stance on belt 1)"),
    Record("t_end", (), _T, "time at the stride's end (the next mid-stance on belt 1)"),
    Record("state", (5,), "non-dimensional", "mid-stance state (theta, omega, y, S, v_sw) at "
           "the stride's start"),
    Record("p_good", (8,), "non-dimensional", "controller after the stride's update (the "
           "learner's and the memory's steps and any pacing)",
           tuple(Column(f"p_{j + 1}", f"controller feedforward term {j + 1} after the stride's "
                                      f"update ({d})", "non-dim") for j, d in enumerate(_P))),
    Record("p_try", (8,), "non-dimensional", "controller tried: p_good plus exploration"),
    Record("J", (), "cost units", "the cost the learner senses (objective plus sensory noise)",
           (Column("cost", "sensed performance objective J of the stride (energy and asymmetry "
                           "terms plus sensory noise): what the learner minimises", "non-dim"),)),
    Record("f_energy", (), "M g^1.5 L^0.5", "metabolic energy rate of the stride"),
    Record("v_belt", (2,), "sqrt(g L)", "belt speeds (belt 1, belt 2) at the stride's start",
           (Column("v_belt1", "belt 1 speed at the stride's start; negative (the belt moves "
                              "backward): treadmill speed in m/s is -v_belt1 sqrt(g L)",
                   "non-dim (sqrt(g L))"),
            Column("v_belt2", "belt 2 speed at the stride's start, as v_belt1",
                   "non-dim (sqrt(g L))"))),
    Record("theta_end", (2,), "rad", f"end-of-stance leg angles {_STEPS}"),
    Record("push_off", (2,), "non-dimensional", f"push-off impulses {_STEPS}"),
    Record("step_time", (2,), _T, f"step times, mid-stance to mid-stance {_STEPS}"),
    Record("first_half_time", (2,), _T, f"durations of the first half of stance {_STEPS}"),
    Record("stance_time", (2,), _T, "stance times on belt 1 and belt 2 (NaN for belt 1 at "
           "stride 0)"),
    Record("step_energy", (2,), "M g L", f"metabolic energy of each step {_STEPS}"),
    Record("work_pushoff", (2,), "M g L", f"push-off work {_STEPS}"),
    Record("work_heelstrike", (2,), "M g L", f"heel-strike work {_STEPS}"),
    Record("fallen", (), "bool", "whether the walker has fallen (at this stride or before)",
           (Column("fallen", "True from the stride the walker fell on (and after); there every "
                             "other column except participant and stride is NaN and phase is "
                             "'fallen'", "bool"),), fill=0.0, dtype="bool"),
)


def declared() -> dict:
    """``{name: Record}``: the stride's records, then every registered component's."""
    out = {r.name: r for r in STRIDE}
    for c in registry.components():
        for r in c.records:
            out.setdefault(r.name, r)
    return out


def names() -> tuple:
    """Every record name :class:`~locad_jax.model.config.Config` may ask for."""
    return tuple(declared())
