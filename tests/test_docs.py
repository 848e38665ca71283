"""The documentation: the site builds (strict: a broken link or a missing page fails), the
command-line page names every command and option, the API reference's modules document
every public name, and the README stays a front door."""

import argparse
import importlib
import inspect
import os
import re
import subprocess
import sys

import pytest

from locad_jax.cli.main import parser

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOCS = os.path.join(ROOT, "docs")


def _read(*path):
    with open(os.path.join(ROOT, *path)) as f:
        return f.read()


@pytest.mark.slow
def test_the_site_builds_strictly(tmp_path):
    p = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet",
                        "--site-dir", str(tmp_path / "site")], cwd=ROOT, capture_output=True,
                       text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    assert (tmp_path / "site" / "api" / "index.html").exists()


def test_the_site_lists_every_page():
    nav = _read("mkdocs.yml")
    pages = [os.path.relpath(os.path.join(d, f), DOCS) for d, _, files in os.walk(DOCS)
             for f in files if f.endswith(".md")]
    missing = [p for p in pages if p not in nav]
    assert not missing, f"pages not in mkdocs.yml's nav: {missing}"


def test_cli_page_names_every_command_and_option():
    page = _read("docs", "CLI.md")
    sub = next(a for a in parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        assert f"## locad {name}" in page, name
        for action in p._actions:
            for flag in action.option_strings:
                assert flag in page, f"locad {name} {flag}"
    from locad_jax.cli import reference

    assert page == reference.page(), "regenerate: python -m locad_jax.cli.reference docs/CLI.md"


#: The modules of the API reference (docs/api.md).
API_MODULES = re.findall(r"^::: (\S+)", _read("docs", "api.md"), flags=re.M)


@pytest.mark.parametrize("name", API_MODULES)
def test_api_modules_document_every_public_name(name):
    module = importlib.import_module(name)
    assert (module.__doc__ or "").strip(), f"{name}: no module docstring"
    undocumented = []
    for attr, value in vars(module).items():
        if attr.startswith("_") or not (inspect.isfunction(value) or inspect.isclass(value)):
            continue
        if getattr(value, "__module__", None) != name:
            continue
        if not (inspect.getdoc(value) or "").strip():
            undocumented.append(attr)
    assert not undocumented, f"{name}: no docstring for {undocumented}"


def test_readme_is_a_front_door():
    text = _read("README.md")
    lines = text.splitlines()
    assert len(lines) <= 250
    assert lines[0] == "```bash" and lines[1].startswith("python3 -m pip install -e . && locad run")
    assert lines[2].startswith("python3 -m pip install -e '.[test]' && python3 -m pytest")
    for page in ("MODEL", "ARCHITECTURE", "EXPERIMENTS", "CLI", "DIFFERENTIABLE",
                 "PERFORMANCE", "SCALING", "REPORT"):
        assert f"docs/{page}.md" in text, page
    for link in re.findall(r"\]\(([^)#]+)", text):
        if not link.startswith("http"):
            assert os.path.exists(os.path.join(ROOT, link)), link


def test_no_measurements_or_history_in_code_comments():
    """Measurements belong in docs/PERFORMANCE.md, history in CHANGELOG.md."""
    pattern = re.compile(r"(20\d\d-\d\d-\d\d|\b\d\d:\d\d UTC|commit [0-9a-f]{7}|measured \d|"
                         r"earlier session|this morning)", re.I)
    hits = []
    for base in ("locad_jax", "analysis", "sweeps", "tests"):
        for d, _, files in os.walk(os.path.join(ROOT, base)):
            for f in files:
                if f.endswith(".py") and f != "test_docs.py":
                    for n, line in enumerate(open(os.path.join(d, f)), 1):
                        if pattern.search(line):
                            hits.append(f"{os.path.relpath(os.path.join(d, f), ROOT)}:{n}")
    assert not hits, hits
