"""The documentation builds from the checkout with warnings as errors, tutorials executed,
and every internal link resolves (Sphinx's ``-W`` turns unresolved references into errors)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
TUTORIALS = ("own_plant", "measured_frf", "campaign", "studies", "fleets")

pytest.importorskip("sphinx")
pytest.importorskip("myst_nb")


@pytest.mark.slow
def test_docs_build_without_warnings(tmp_path):
    if not (DOCS / "conf.py").exists():
        pytest.skip("no docs/ in this tree (installed package only)")
    out = tmp_path / "html"
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
         "-d", str(tmp_path / "doctrees"), str(DOCS), str(out)],
        capture_output=True, text=True, timeout=1500)
    assert proc.returncode == 0, proc.stderr[-4000:]
    pages = {p.relative_to(out).as_posix() for p in out.rglob("*.html")}
    for page in ("index.html", "conventions.html", "theory/ilc_loop.html",
                 "theory/mimo_zpetc.html", "theory/hinf.html", "cli.html", "api/index.html"):
        assert page in pages
    # every E-number the docstrings cite is defined in the theory pages
    theory = " ".join((out / "theory" / f).read_text(encoding="utf-8")
                      for f in ("ilc_loop.html", "multiloop.html", "zpetc.html",
                                "mimo_zpetc.html", "hinf.html"))
    for k in range(1, 12):
        assert f"(E{k})" in theory, f"E{k} is not defined in the theory pages"
    # executed tutorials: every one is built and its figures are in the built page
    for name in TUTORIALS:
        assert f"tutorials/{name}.html" in pages, f"tutorial {name} was not built"
    for page in (out / "tutorials").glob("*.html"):
        if page.name != "index.html":
            assert "<img" in page.read_text(encoding="utf-8"), f"{page.name} has no figure"
    # the API reference: one non-empty generated page per subpackage listed in api/index.md
    listed = re.findall(r"^\s+(mimoilc\.[a-z_.]+)\s*$",
                        (DOCS / "api" / "index.md").read_text(encoding="utf-8"), re.M)
    assert len(listed) >= 10, listed
    for mod in listed:
        page = out / "api" / "generated" / f"{mod}.html"
        assert page.exists(), f"no API page for {mod}"
        html = page.read_text(encoding="utf-8")
        assert 'class="autosummary' in html or 'class="py ' in html, f"API page of {mod} is empty"
    # no page cites the spec outside the repository
    for page in out.rglob("*.html"):
        assert "THEORY.md" not in page.read_text(encoding="utf-8"), page.name
