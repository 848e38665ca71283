"""Atomic writing of results: a crash or Ctrl-C never leaves a half file."""

import json
import math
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


def write_parquet(df, path, columns: dict | None = None, metadata: dict | None = None):
    """Write a DataFrame to Parquet atomically.

    ``columns`` (``{column: {"unit", "description"}}``) goes into the schema
    metadata as JSON under ``b"locad.columns"`` and into each field's metadata
    (``b"unit"``, ``b"description"``); ``metadata`` (``{name: text}``) adds
    further schema metadata. Only the columns that are not floating point are
    dictionary-encoded (labels, indices, flags): a column of distinct floats would fill a
    dictionary only to fall back to plain encoding, at more than twice the writing time.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    if columns:
        fields = [f.with_metadata({b"unit": columns[f.name]["unit"].encode(),
                                   b"description": columns[f.name]["description"].encode()})
                  if f.name in columns else f for f in table.schema]
        meta = {**(table.schema.metadata or {}), b"locad.columns": json.dumps(columns).encode()}
        table = table.cast(pa.schema(fields, metadata=meta))
    if metadata:
        table = table.replace_schema_metadata(
            {**(table.schema.metadata or {}), **{k.encode(): v.encode() for k, v in metadata.items()}})
    dictionary = [f.name for f in table.schema if not pa.types.is_floating(f.type)]
    _atomic(path, lambda tmp: pq.write_table(table, tmp, use_dictionary=dictionary))


def json_safe(obj):
    """``obj`` with non-finite floats as the strings "inf", "-inf", "nan" (``float()``
    reads them back) and numpy scalars and arrays as Python numbers and lists."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "tolist"):
        return json_safe(obj.tolist())
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj


def write_json(obj, path):
    """Write strict JSON atomically (non-finite floats as strings, see :func:`json_safe`)."""
    text = json.dumps(json_safe(obj), indent=1, allow_nan=False)
    write_text(text + "\n", path)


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
