"""Atomic writing of results: a crash or Ctrl-C never leaves a half file."""

import json
import os
import tempfile


def _atomic(path, write):
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".tmp-", suffix=os.path.basename(path))
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def write_parquet(df, path):
    """Write a DataFrame to Parquet atomically."""
    _atomic(path, lambda tmp: df.to_parquet(tmp, index=False))


def write_json(obj, path):
    """Write JSON atomically."""
    def w(tmp):
        with open(tmp, "w") as f:
            json.dump(obj, f, indent=1, default=float)
    _atomic(path, w)


def save_figure(fig, path):
    """Save a matplotlib figure atomically (PNG)."""
    _atomic(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))


def write_csv(df, path):
    """Write a DataFrame to CSV atomically."""
    _atomic(path, lambda tmp: df.to_csv(tmp, index=False))


def write_text(text: str, path):
    """Write text atomically."""
    def w(tmp):
        with open(tmp, "w") as f:
            f.write(text)
    _atomic(path, w)
