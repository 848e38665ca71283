"""Named experiments: a protocol, parameter changes and the figure they reproduce.

Each experiment carries the release's run-type name as an alias. This first
registry covers the release's classic split-belt family (paper Figs. 2a, 3,
4a-d); further run types are added as data in the same form.
"""

from typing import NamedTuple

from . import protocols as pr
from .params import Params, replace_params


class Experiment(NamedTuple):
    """A runnable experiment.

    Attributes:
      name: readable name (used by the command line).
      alias: the release's run-type name.
      figure: the paper figure it reproduces (release numbering in PROTOCOLS.md).
      description: one line.
      protocol: the belt protocol.
      n_strides: strides simulated by the release.
      settings: parameter changes from the defaults (``Params`` names).
    """

    name: str
    alias: str
    figure: str
    description: str
    protocol: pr.Protocol
    n_strides: int
    settings: dict

    def params(self, **overrides) -> Params:
        """Default parameters with this experiment's settings and ``overrides``."""
        return replace_params(replace_params(Params(), **self.settings), **overrides)


def _classic(name, alias, figure, description, **settings):
    return Experiment(name, alias, figure, description, pr.CLASSIC_SPLIT_BELT, 3950, settings)


_ALL = [
    _classic("classic-split-belt", "figure2aRegularSplitBelt", "Fig. 2a",
             "classic split belt, energy plus a small asymmetry cost"),
    _classic("classic-split-belt-pure-energy", "figure2aRegularSplitBeltPureEnergy", "Fig. 2a",
             "classic split belt, energy only", lambda_energy=1.0, nominal_energy=0.068),
    _classic("classic-split-belt-pure-symmetry", "figure2aAndfig8PureSymmetry", "Fig. 2a / 8a",
             "classic split belt, step-length symmetry only", lambda_energy=0.0,
             nominal_energy=0.0),
    _classic("no-learning-no-memory", "figure3aTurnOffMemoryAndLearning", "Fig. 3a (paper 4a)",
             "learner and memory use switched off", learning_rate=0.0, memory_rate=0.0),
    _classic("learning-rate-default", "figure3bDifferentLearningRates_Default12", "Fig. 3b",
             "learning rate 1.2e-4 (default)"),
    _classic("learning-rate-higher", "figure3bDifferentLearningRates_Higher24", "Fig. 3b",
             "learning rate 2.4e-4", learning_rate=2.4e-4),
    _classic("learning-rate-lower", "figure3bDifferentLearningRates_Lower04", "Fig. 3b",
             "learning rate 4e-5", learning_rate=4e-5),
    _classic("learning-rate-much-lower", "figure3bDifferentLearningRates_MuchLower001", "Fig. 3b",
             "learning rate 1e-5", learning_rate=1e-5),
    _classic("memory-rate-default", "figure3cDifferentLearningRatesTowardMemory_Default01",
             "Fig. 3c", "rate toward memory 0.01 (default)"),
    _classic("memory-rate-higher", "figure3cDifferentLearningRatesTowardMemory_Higher05",
             "Fig. 3c", "rate toward memory 0.05", memory_rate=0.05),
    _classic("memory-rate-much-higher", "figure3cDifferentLearningRatesTowardMemory_Higher1",
             "Fig. 3c", "rate toward memory 0.1", memory_rate=0.1),
    _classic("memory-rate-lower", "figure3cDifferentLearningRatesTowardMemory_Lower002",
             "Fig. 3c", "rate toward memory 0.002", memory_rate=0.002),
    _classic("memory-rate-zero", "figure3cDifferentLearningRatesTowardMemory_Zero", "Fig. 3c",
             "no movement toward memory", memory_rate=0.0),
] + [
    _classic(f"sensory-noise-{tag}", f"figure3dDifferentSensoryNoiseLevels{alias}", "Fig. 3d",
             f"energy sensory noise {level:g}" + (" (default)" if level == 1e-4 else ""),
             **({} if level == 1e-4 else {"energy_noise_mult": level, "energy_noise_add": level}))
    for tag, alias, level in [
        ("default", "Default0p0001", 1e-4), ("0.001", "Higher0p001", 1e-3),
        ("0.01", "Higher0p01", 1e-2), ("0.05", "Higher0p05", 5e-2), ("0.1", "Higher0p1", 0.1),
        ("0.2", "Higher0p2", 0.2)]
] + [
    _classic("low-feedback-gains", "figure5SeriesOfFeedbackGainsAndFalling", "Fig. 5 (paper 3)",
             "all feedback gains x0.075 with velocity and energy noise",
             energy_noise_add=0.0025, velocity_noise=0.0025, gain_scaling=0.075),
]

REGISTRY = {e.name: e for e in _ALL}
ALIASES = {e.alias: e.name for e in _ALL}


def get(name: str) -> Experiment:
    """Experiment by name or release alias (ValueError lists the known ones)."""
    key = ALIASES.get(name, name)
    if key not in REGISTRY:
        raise ValueError(f"unknown experiment {name!r}; known: {', '.join(REGISTRY)} "
                         "(or a release run-type name, see `locad experiments`)")
    return REGISTRY[key]
