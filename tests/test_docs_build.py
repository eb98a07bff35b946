"""The documentation builds from the checkout with warnings as errors, tutorials executed,
and every internal link resolves (Sphinx's ``-W`` turns unresolved references into errors; the
built pages' relative links and anchors are then checked file by file, no network).

The build runs with ``-j auto``: the tutorials execute in parallel processes. In the fresh
build folder every tutorial is executed once (conf.py: jupyter-cache, keyed on the code, in a
folder named after the library's digest, under the build's temporary folder; a build removes
the caches of older digests).

The build is a separate process: when this test is among the selected ones, tests/conftest.py
starts it as soon as collection ends (:func:`start_build`), so that it runs on the second core
while the rest of the suite runs on the first; the test waits for it and checks what it wrote.
Alone, or selected with others, the build and its checks are the same."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlsplit

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
TUTORIALS = ("own_plant", "measured_frf", "campaign", "studies", "fleets")
#: seconds the whole build may take
BUILD_TIMEOUT = 1500

pytest.importorskip("sphinx")
pytest.importorskip("myst_nb")


class _Links(HTMLParser):
    """The ``href``/``src`` targets and the ``id`` anchors of one HTML page."""

    def __init__(self):
        super().__init__()
        self.targets: list[str] = []
        self.ids: set[str] = set()

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if a.get("id"):
            self.ids.add(a["id"])
        if tag == "a" and a.get("name"):
            self.ids.add(a["name"])
        for key in ("href", "src"):
            if a.get(key) and not (tag == "link" and key == "href" and "stylesheet" not in
                                   (a.get("rel") or "")):
                self.targets.append(a[key])


def _parse(page: Path) -> _Links:
    p = _Links()
    p.feed(page.read_text(encoding="utf-8"))
    return p


def broken_links(out: Path) -> list[str]:
    """Relative links of the built site whose file or ``#anchor`` does not exist."""
    parsed: dict[Path, _Links] = {}

    def get(page: Path) -> _Links:
        if page not in parsed:
            parsed[page] = _parse(page)
        return parsed[page]

    broken = []
    for page in sorted(out.rglob("*.html")):
        for target in get(page).targets:
            u = urlsplit(target)
            if u.scheme or u.netloc or target.startswith(("mailto:", "javascript:")):
                continue  # external: not checked (no network)
            dest = page if not u.path else (page.parent / unquote(u.path)).resolve()
            if dest.is_dir():
                dest = dest / "index.html"
            if not dest.exists():
                broken.append(f"{page.relative_to(out)}: {target} (no such file)")
            elif u.fragment and dest.suffix == ".html" and unquote(u.fragment) not in get(dest).ids:
                broken.append(f"{page.relative_to(out)}: {target} (no such anchor)")
    return broken


def test_broken_links_finds_a_missing_page_and_anchor(tmp_path):
    (tmp_path / "a.html").write_text('<p id="x"></p><a href="b.html">b</a>'
                                     '<a href="a.html#x">x</a><a href="#y">y</a>'
                                     '<a href="https://example.org/">ext</a>', encoding="utf-8")
    assert broken_links(tmp_path) == ["a.html: b.html (no such file)",
                                      "a.html: #y (no such anchor)"]


def test_execution_cache_keeps_only_the_current_library(tmp_path):
    """conf.py puts the tutorials' cache in ``<build>/.jupyter_cache/<digest>`` and removes the
    caches of other digests (they can never be used again), nothing else in that folder."""
    import importlib.util
    from types import SimpleNamespace

    spec = importlib.util.spec_from_file_location("_docs_conf", DOCS / "conf.py")
    conf = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(conf)
    root = tmp_path / ".jupyter_cache"
    stale, other = root / "0123456789abcdef", root / "notes"
    stale.mkdir(parents=True)
    other.mkdir()
    config = SimpleNamespace()
    conf._execution_cache(SimpleNamespace(outdir=str(tmp_path / "html")), config)
    digest = conf._library_digest()
    assert config.nb_execution_cache_path == str((root / digest).resolve())
    assert re.fullmatch(r"[0-9a-f]{16}", digest) and digest != stale.name
    assert not stale.exists() and other.is_dir()


class _Build:
    """One Sphinx build from scratch into a fresh temporary folder, in its own process group
    (Sphinx's ``-j auto`` workers and the tutorials' kernels are its children); its output goes
    to files, so nothing blocks while nobody reads it.

    The build runs at a lower CPU priority (``nice -n 5``): when the tests use both cores they
    get them first (numpy's BLAS threads wait for each other: on the shared machine a BLAS
    thread waiting for a core made a 400 x 400 Schur form 30 times slower), and the build
    takes the core the tests leave idle. Not lower: on a machine loaded by other work the
    build must still finish within its timeouts."""

    def __init__(self):
        self.root = Path(tempfile.mkdtemp(prefix="mimoilc-docs-"))
        self.out = self.root / "html"
        self._log = open(self.root / "sphinx.log", "w+", encoding="utf-8")  # noqa: SIM115
        nice = shutil.which("nice")
        self.proc = subprocess.Popen(
            ([nice, "-n", "5"] if nice else [])
            + [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-j", "auto", "-b",
               "html", "-d", str(self.root / "doctrees"), str(DOCS), str(self.out)],
            stdout=subprocess.DEVNULL, stderr=self._log, text=True, start_new_session=True)

    def wait(self) -> tuple[int, str]:
        """The return code and the end of Sphinx's messages (warnings and errors)."""
        try:
            rc = self.proc.wait(timeout=BUILD_TIMEOUT)
        except subprocess.TimeoutExpired:
            self.stop()
            raise
        self._log.seek(0)
        return rc, self._log.read()[-4000:]

    def stop(self) -> None:
        """End the build (its whole process group) if it still runs; remove its folder."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.proc.wait()
        self._log.close()
        shutil.rmtree(self.root, ignore_errors=True)


_BUILD: _Build | None = None


def start_build() -> None:
    """Start the build now (tests/conftest.py calls this once the selected tests are known)."""
    global _BUILD
    if _BUILD is None and (DOCS / "conf.py").exists():
        _BUILD = _Build()


def stop_build() -> None:
    """End and remove the build if it is still there (at the end of the session)."""
    global _BUILD
    if _BUILD is not None:
        _BUILD.stop()
        _BUILD = None


@pytest.mark.slow
def test_docs_build_without_warnings():
    if not (DOCS / "conf.py").exists():
        pytest.skip("no docs/ in this tree (installed package only)")
    start_build()  # already running when started by conftest.py
    rc, stderr = _BUILD.wait()
    out = _BUILD.out
    assert rc == 0, stderr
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
    # every relative link and anchor of the built site resolves
    broken = broken_links(out)
    assert not broken, "\n".join(broken[:20])
    # no page cites the spec outside the repository
    for page in out.rglob("*.html"):
        assert "THEORY.md" not in page.read_text(encoding="utf-8"), page.name
