"""Blocks of rows: every population runs as blocks of :data:`LARGE_ROWS` rows while
enough rows remain, then of :data:`BLOCK_ROWS` rows.

Two compiled shapes for every population size, and a row's numbers are bitwise the same
whatever the population around it: a block of any multiple of 8 rows (the widest CPU
vector, AVX-512's eight doubles) gives each row the same bits (measured over every record
of 9 experiments' programs, the whole 3,950 strides of the classic split belt; a test
checks it), while a batch of 1 or 3 rows does not (XLA's scalar remainder loop). The
runner simulates, and the table derives its measures, block by block.
"""

import numpy as np

#: Rows of the small block: populations below :data:`LARGE_ROWS` rows per device run as
#: these only (one compiled shape for them all).
BLOCK_ROWS = 16
#: Rows of the large block (docs/PERFORMANCE.md: the cost of small blocks).
LARGE_ROWS = 256


def block_index(n_rows: int, devices: int = 1) -> list:
    """Rows of each block, index arrays covering ``0 .. n_rows - 1`` in order: ``devices``
    blocks of :data:`LARGE_ROWS` at a time while at least ``devices * LARGE_ROWS`` rows
    remain, then blocks of :data:`BLOCK_ROWS`, the last padded with copies of its first
    row."""
    out, a = [], 0
    while n_rows - a >= devices * LARGE_ROWS:
        out += [np.arange(a + i * LARGE_ROWS, a + (i + 1) * LARGE_ROWS) for i in range(devices)]
        a += devices * LARGE_ROWS
    for a in range(a, n_rows, BLOCK_ROWS):
        ix = np.arange(a, min(a + BLOCK_ROWS, n_rows))
        out.append(np.concatenate([ix, np.full(BLOCK_ROWS - len(ix), a)]))
    return out
