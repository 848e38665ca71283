"""Fixed blocks of rows: every population runs as blocks of :data:`BLOCK_ROWS` rows.

One compiled shape for every population size: a row's numbers are bitwise
the same whatever the population around it (batch shapes 8, 16 and 24 give
last-bit differences on a CPU; a fixed shape does not). The runner
simulates, and the table derives its measures, block by block.
"""

import numpy as np

#: Rows per block (docs/PERFORMANCE.md: the cost of small blocks at large populations).
BLOCK_ROWS = 16


def block_index(n_rows: int) -> list:
    """Rows of each block: (BLOCK_ROWS,) index arrays covering ``0 .. n_rows - 1`` in order,
    the last block padded with copies of its first row."""
    out = []
    for a in range(0, n_rows, BLOCK_ROWS):
        ix = np.arange(a, min(a + BLOCK_ROWS, n_rows))
        out.append(np.concatenate([ix, np.full(BLOCK_ROWS - len(ix), a)]))
    return out
