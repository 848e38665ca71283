"""The ``locad`` command: list experiments and run them for a population.

    locad experiments
    locad run EXPERIMENT [--participants N] [--seed S] [--strides N]
              [--with COMPONENT ...] [--set NAME=VALUE ...] [--vary NAME=DIST ...]
              [--out DIR]
    locad run --from RUN.json [--out DIR]
    locad sweep NAME|SPEC.toml [--out DIR] [--chunk-rows N] [--vary NAME=DIST ...]
                [--scheduler ADDRESS | --workers N]
    locad params
    locad components
    locad report [--participants N] [--seed S] [--vary NAME=DIST ...] [--out DIR]
    locad claims [--grid SPEC] [--participants N] [--strides N] [--out DIR]
                 [--scheduler ADDRESS | --workers N]
    locad compare EXPERIMENT [--participants N] [--seed S] [--strides N]
              [--theories A,B,...] [--out DIR]
    locad fit OBSERVED.csv --experiment NAME --fit NAME[,NAME...] [--strides N]
              [--seed S] [--participants-model K] [--out DIR]

:mod:`.main` parses the command line and dispatches; :mod:`.commands` runs
each command through the workflows (:mod:`locad_jax.workflows`), checking
the input and the output folder first (:mod:`.arguments`) and writing the
table, run record and figure atomically. Bad input gives one line
(``locad: error: ...``, exit 2) before anything runs; Ctrl-C gives one line (exit 130). JAX, pandas and matplotlib
are imported only by the commands that simulate, so ``locad experiments`` and
``locad --help`` start at once. JAX's persistent compilation cache and the cache of
the model's programs (:mod:`locad_jax.numerics.programs`) are on
(``$XDG_CACHE_HOME/locad_jax/{jax,programs}``, else under ``~/.cache/locad_jax``) unless
``--no-compile-cache`` or ``LOCAD_NO_COMPILE_CACHE=1``. The command's arrays are in
ordinary pages (``NUMPY_MADVISE_HUGEPAGE=0`` unless set: numpy's transparent huge pages
stalled the table's first touches where the kernel compacts memory for them;
docs/PERFORMANCE.md).
"""

import os

os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")       # read when numpy is imported

from .arguments import parse_sets
from .main import main, parser

__all__ = ["main", "parse_sets", "parser"]
