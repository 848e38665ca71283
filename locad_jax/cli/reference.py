"""docs/CLI.md, generated from the parser: ``python -m locad_jax.cli.reference
docs/CLI.md`` (a test checks the page is current)."""

import argparse
import contextlib
import io
import os
import sys

INTRO = """\
# The `locad` command

`locad COMMAND --help` prints a command's options with their defaults; this
page lists them all (generated from the parser by `python -m
locad_jax.cli.reference docs/CLI.md`). Bad input gives one line, `locad:
error: ...` naming the file or the flag, and exit status 2 before anything
runs or is written; a run in which every participant falls writes its files
and exits with status 3; Ctrl-C gives one line and exit status 130 (files
already written are complete; Ctrl-C while a run writes its results waits
until they are written; a sweep says how many chunks are done and the
command that resumes it). The commands that simulate keep compiled programs
in two caches under `$XDG_CACHE_HOME/locad_jax` (else `~/.cache/locad_jax`): JAX's
persistent compilation cache (`jax/`) and the model's own programs (`programs/`,
loaded without tracing the model again: about 2 s less per command;
`locad_jax.numerics.programs`); `--no-compile-cache` or `LOCAD_NO_COMPILE_CACHE=1`
turns both off. File formats: [Experiments and sweeps](EXPERIMENTS.md), also
printed by `locad docs experiments` and `locad docs sweeps`.
"""


def page() -> str:
    """The page: :data:`INTRO`, then each command's ``--help`` (100 columns wide)."""
    from .main import parser

    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "100"
    try:
        ap = parser()
        sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
        parts = [INTRO]
        for name, p in sub.choices.items():
            text = io.StringIO()
            with contextlib.redirect_stdout(text):
                p.print_help()
            parts.append(f"## locad {name}\n\n```\n{text.getvalue().rstrip()}\n```\n")
    finally:
        if old is None:
            os.environ.pop("COLUMNS")
        else:
            os.environ["COLUMNS"] = old
    return "\n".join(parts)


if __name__ == "__main__":
    with open(sys.argv[1], "w") as f:
        f.write(page())
