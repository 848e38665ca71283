"""docs/DIFFERENTIABLE.md: every section's code blocks run (in order, one namespace per section)."""

import os
import re

import pytest

DOC = os.path.join(os.path.dirname(__file__), "..", "docs", "DIFFERENTIABLE.md")


def sections() -> dict:
    """``{heading: [code blocks]}``; the text before the first ``##`` is the section "intro"."""
    out, name = {}, "intro"
    for line_block in re.split(r"^(## .*)$", open(DOC).read(), flags=re.M):
        if line_block.startswith("## "):
            name = line_block[3:].strip()
            continue
        blocks = re.findall(r"```python\n(.*?)```", line_block, flags=re.S)
        if blocks:
            out[name] = blocks
    return out


def test_doc_has_examples():
    assert "intro" in sections()


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(sections()))
def test_doc_section_runs(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)     # examples that write files write them here
    namespace = {"__name__": f"doc_{name}"}
    for code in sections()[name]:
        exec(compile(code, f"DIFFERENTIABLE.md: {name}", "exec"), namespace)
