"""The newcomer exercise: a component from outside the package (tests/plugins/
constant_torque.py, one module ending in one registration line) runs from ``simulate``,
from a TOML experiment and from ``locad run``, with no change to the package."""

import importlib
import os
import shutil
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

import locad_jax as lj
from locad_jax.workflows import experiments as ex
from locad_jax.workflows import runner

PLUGINS = os.path.join(os.path.dirname(__file__), "plugins")


@pytest.fixture(scope="module", autouse=True)
def constant_torque():
    """The user's module, imported (which registers the component) while this module's
    tests run, then the component removed, so that the rest of the suite sees the
    package's own components only."""
    sys.path.insert(0, PLUGINS)
    try:
        module = importlib.import_module("constant_torque")
        yield module
    finally:
        lj.registry.unregister("constant_torque")
        sys.modules.pop("constant_torque", None)
        sys.path.remove(PLUGINS)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TIED = lj.make_schedule([[0.0, -0.35, -0.35]])
ON = 20.0                       # time units: about the start of stride 6
N = 14
TOML = f"""
name = "constant-torque"
strides = {N}
imports = ["constant_torque"]
[config]
devices = ["constant_torque"]
[settings]
constant_torque = {{ magnitude = 0.02, start_time = {ON} }}
[[phase]]
seconds = 60
v1 = 0.35
"""


def _params(magnitude):
    group = sys.modules["constant_torque"].ConstantTorque(magnitude, ON)
    return lj.Params(constant_torque=group)


@pytest.fixture(scope="module")
def runs(constant_torque):
    key = jax.random.key(1)
    plain = lj.simulate(key, lj.Params(), TIED, lj.Config(n_strides=N))
    selected = lj.Config(n_strides=N, devices=("constant_torque",))
    zero = lj.simulate(key, _params(0.0), TIED, selected)
    push = lj.simulate(key, _params(0.02), TIED, selected)
    return plain, zero, push


def test_registered_component_is_a_parameter_group_and_a_device(constant_torque):
    assert lj.registry.get("constant_torque").slot == "device"
    assert "constant_torque.magnitude" in lj.specs()
    assert isinstance(lj.Params().constant_torque, constant_torque.ConstantTorque)


def test_runs_from_simulate(runs):
    plain, zero, push = runs
    t = np.asarray(plain.records["t_start"])
    before = t + np.asarray(plain.records["step_time"]).sum(axis=1) <= ON
    assert 3 <= before.sum() < N - 3
    # Before it acts the torque changes nothing; at magnitude 0 only the half step that
    # holds its switch-on is split there, which moves its quadrature by the method's own
    # error (about 1e-10 on a smooth step: docs/PERFORMANCE.md, accuracy).
    np.testing.assert_array_equal(push.records["step_time"][before],
                                  plain.records["step_time"][before])
    np.testing.assert_allclose(zero.records["step_time"], plain.records["step_time"], rtol=0,
                               atol=1e-9)
    # A forward torque speeds the body through stance: the first stride after it switches
    # on is shorter (the controller then slows the walker back toward its nominal speed).
    first = int(np.argmax(t >= ON))
    # Here: 0.12 shorter (the split half step moved the zero run by 4.4e-12, atol above);
    # 0.05 is less than half the effect.
    assert np.all(np.asarray(push.records["step_time"])[first]
                  < np.asarray(plain.records["step_time"])[first] - 0.05)


def test_its_torque_enters_the_stance_dynamics(constant_torque):
    """A half step with the component's force: theta'' = sin(theta) + a (tied belts), against
    an independent integration (scipy's DOP853 at 1e-12)."""
    from scipy.integrate import solve_ivp

    from locad_jax.model import halfstep

    a, theta0, omega0, theta1 = 0.05, -0.3, 0.45, 0.3
    cfg = lj.resolve(lj.Config(devices=("constant_torque",)), TIED, _params(a))
    force = constant_torque.Force(jnp.asarray(a), jnp.asarray(-jnp.inf))
    h = halfstep.half_step(jnp.asarray(theta0), jnp.asarray(omega0), jnp.asarray(0.0),
                           jnp.asarray(theta1), 0, TIED, (force,), cfg)
    hit = lambda t, y: y[0] - theta1  # noqa: E731
    hit.terminal = True
    sol = solve_ivp(lambda t, y: [y[1], np.sin(y[0]) + a], (0.0, 10.0), [theta0, omega0],
                    method="DOP853", rtol=1e-12, atol=1e-12, events=hit)
    # The half step's quadrature agrees with such integrations to about 1e-10 (smooth case).
    np.testing.assert_allclose(float(h.t), sol.t_events[0][0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(float(h.omega), sol.y_events[0][0][1], rtol=0, atol=1e-9)


def test_set_without_selecting_it_is_an_error_naming_both():
    with pytest.raises(ValueError, match="params constant_torque: .*'constant_torque'.*devices"):
        lj.simulate(jax.random.key(1), _params(0.02), TIED, lj.Config(n_strides=N))


def test_runs_from_a_toml_experiment_and_the_command(tmp_path):
    shutil.copy(os.path.join(PLUGINS, "constant_torque.py"), tmp_path / "constant_torque.py")
    path = tmp_path / "constant_torque.toml"
    path.write_text(TOML)
    exp = ex.load_toml(str(path))
    assert exp.config["devices"] == ("constant_torque",)
    by_toml = runner.run(exp, 2, seed=0)
    by_python = runner.run(ex.Experiment("p", "", "", "", exp.protocol, N,
                                         {"constant_torque.magnitude": 0.02,
                                          "constant_torque.start_time": ON},
                                         config={"devices": ("constant_torque",)}), 2, seed=0)
    for k in by_toml.records:
        np.testing.assert_array_equal(by_toml.records[k], by_python.records[k], err_msg=k)
    out = tmp_path / "run"
    p = subprocess.run([sys.executable, "-m", "locad_jax.cli", "run", str(path), "--participants",
                        "2", "--quiet", "--no-compile-cache", "--out", str(out)],
                       capture_output=True, text=True, cwd=tmp_path,
                       env=dict(os.environ, PYTHONPATH=ROOT))
    assert p.returncode == 0, p.stderr
    df = pd.read_parquet(out / "strides.parquet")
    table = by_toml.table(exp.protocol)
    np.testing.assert_array_equal(df["step_length_odd"].to_numpy(),
                                  table["step_length_odd"].to_numpy())


def test_a_component_declares_the_state_it_keeps_by_field_names():
    from locad_jax.model.component import Component

    hooks = {"propose": lambda s, i, p: (s, None), "update": lambda s, i, p: (s, None)}
    assert Component("mine", "learner", hooks, keeps_when_stopped=["window"]) \
        .keeps_when_stopped == ("window",)
    with pytest.raises(ValueError, match="'mine': keeps_when_stopped='window': must be a tuple"):
        Component("mine", "learner", hooks, keeps_when_stopped="window")
