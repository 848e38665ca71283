"""docs/FITTING.md's worked example and its shipped dataset (issue 23, items 9 and 10).

The example's code blocks run in order in one namespace, in a temporary folder; then
every fit it wrote must recover the dataset's truth (simulated with noise seed 7, fitted
with seed 1), and the theory comparison must hold what it can (nested theories). The
shipped files must be what their generator simulates.
"""

import json
import os
import re

import numpy as np
import pandas as pd
import pytest

from locad_jax.tools import fitting_example
from locad_jax.workflows import experiments, fitting

DOC = os.path.join(os.path.dirname(__file__), "..", "docs", "FITTING.md")
#: Allowed relative error of each fit's learning rate: the recovery tests' bounds (the
#: spread over fit seeds of such fits with 4 participants x 400 strides, docs/FITTING.md's
#: Recovery): 15% from windows of step lengths, 10% from every stride, 20% from energy alone.
RECOVERY = {"windows": 0.15, "wide": 0.10, "energy": 0.20, "conditions": 0.15}


def _blocks():
    example = open(DOC).read().split("\n## ", 2)[1]        # the page's first section
    return re.findall(r"```python\n(.*?)```", example, flags=re.S)


def test_the_example_section_has_code():
    assert len(_blocks()) >= 5


def test_the_shipped_dataset_loads_in_its_formats():
    d = fitting_example.DATA
    assert set(os.listdir(d)) == set(fitting_example.FILES)
    wide = fitting.load_observed(os.path.join(d, "wide.csv"), format="wide",
                                 id_column="subject", count_column="num_strides")
    counts = wide.groupby("participant").stride.agg(["min", "max"])
    assert counts["min"].eq(fitting_example.FIRST_RECORDED).all()
    assert counts["max"].tolist() == [n - 1 for n in fitting_example.WIDE_COUNTS]
    conds = {c: experiments.find(os.path.join(d, f))
             for f, (c, _, _) in fitting_example.EXPERIMENTS.items()}
    cond = fitting.load_observed(os.path.join(d, "conditions.csv"), conds)
    assert sorted(cond.condition.unique()) == ["narrow", "wide"]


@pytest.mark.slow
def test_the_shipped_dataset_is_what_its_generator_simulates(tmp_path):
    """Regenerated on this machine: equal to the files' written precision (values are
    rounded to 1e-8 asymmetry, 1e-6 m, 1e-5 percent; a rounding may flip by one unit where
    another CPU's last bits differ)."""
    fresh = fitting_example.simulate(str(tmp_path))
    for f in fitting_example.FILES:
        shipped = os.path.join(fitting_example.DATA, f)
        if f.endswith((".toml", ".json")):
            assert open(fresh[f]).read() == open(shipped).read(), f
            continue
        a, b = pd.read_csv(fresh[f]), pd.read_csv(shipped)
        assert list(a.columns) == list(b.columns) and len(a) == len(b), f
        for c in a.columns:
            if a[c].dtype.kind == "f":
                quantum = {"step_length_left": 1e-6, "step_length_right": 1e-6,
                           "energy_percent_change": 1e-5, "time_s": 0.0}.get(c, 1e-8)
                # One written unit may flip (docstring); 1.01 covers the binary error of a
                # difference of two rounded decimals, 1e-12 their reading; time_s is whole seconds.
                np.testing.assert_allclose(a[c], b[c], rtol=0, atol=1.01 * quantum + 1e-12,
                                           err_msg=f"{f}: {c}")
            else:
                assert a[c].tolist() == b[c].tolist(), f"{f}: {c}"


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    """The example run: its namespace and folder."""
    d = tmp_path_factory.mktemp("fitting-example")
    cwd = os.getcwd()
    os.chdir(d)
    try:
        namespace = {"__name__": "doc_fitting"}
        for i, code in enumerate(_blocks()):
            exec(compile(code, f"FITTING.md: block {i + 1}", "exec"), namespace)
    finally:
        os.chdir(cwd)
    return d, namespace


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(RECOVERY))
def test_the_example_recovers_the_truth(example, name):
    d, _ = example
    truth = json.load(open(d / "example" / "truth.json"))["truth"]["learning_rate"]
    rec = json.load(open(d / "fits" / name / "fit.json"))
    fitted = rec["parameters"]["learning_rate"]["value"]
    print(f"{name}: true {truth:.4g}, fitted {fitted:.4g} ({fitted / truth - 1:+.1%})")
    assert abs(fitted / truth - 1) < RECOVERY[name]
    assert rec["seed"] != json.load(open(d / "example" / "truth.json"))["seed"]
    assert (d / "fits" / name / "fit.png").stat().st_size > 1000


@pytest.mark.slow
def test_the_example_compares_the_theories(example):
    """Both theories ranked by held-out error with the paired test; energy-plus-symmetry
    contains symmetry (lambda_energy = 0), so its in-sample error is at most symmetry's
    (5%: the optimisers' 3% tolerance in log space). Which ranks first is within the noise
    on these 400 strides (docs/FITTING.md); tests/test_fit.py checks the ranking."""
    d, _ = example
    table = pd.read_csv(d / "fits" / "theories" / "theories.csv").set_index("theory")
    assert sorted(table.index) == ["energy-plus-symmetry", "symmetry"]
    assert sorted(table["rank"]) == [1, 2]
    e, sym = table.loc["energy-plus-symmetry"], table.loc["symmetry"]
    assert e.in_sample_mse <= 1.05 * sym.in_sample_mse
    assert e.k == 3 and sym.k == 2 and 0.0 < table.p_vs_best.min() <= 1.0
    assert (d / "fits" / "theories" / "theories.png").stat().st_size > 1000
