"""``python -m locad_jax.cli``: the ``locad`` command."""

import sys

from .main import main

sys.exit(main())
