"""The documentation site (mkdocs.yml, docs/) is built from the code: the API reference
documents every public name, the command-line page is the parsers' own help, every page is
in the navigation, and the pages link only within the site (`mkdocs build --strict`, run by
`.ci/run`, checks the rest: links, anchors, the docstrings' rendering)."""

from __future__ import annotations

import importlib
import importlib.util
import pathlib
import re
import types

import jaxdrill as jd

ROOT = pathlib.Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
SUBPACKAGES = ("model", "solve", "analysis", "sweeps", "optimise", "plots", "cli")


def _public(mod) -> list[str]:
    """A subpackage's public names: its `__all__`, else every name it binds that is neither
    private nor a module."""
    if hasattr(mod, "__all__"):
        return list(mod.__all__)
    return [n for n, v in vars(mod).items() if not n.startswith("_") and not isinstance(v, types.ModuleType)]


def _resolve(dotted: str):
    """The object a `::: dotted.name` block names: the longest importable module prefix,
    then attributes."""
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ImportError:
            continue
        for part in parts[k:]:
            obj = getattr(obj, part)
        return obj
    raise ImportError(dotted)


def _documented() -> set[str]:
    """The dotted names of every `::: name` block of the API pages (docs/api/*.md)."""
    names = set()
    for page in sorted((DOCS / "api").glob("*.md")):
        names |= set(re.findall(r"^::: ([\w.]+)\s*$", page.read_text(), flags=re.M))
    return names


def test_all_lists_the_reexported_names():
    """`jaxdrill.__all__` is the set of names `jaxdrill/__init__.py` re-exports (not the
    subpackages, not `__version__`), each once."""
    bound = {n for n, v in vars(jd).items() if not n.startswith("_") and not isinstance(v, types.ModuleType)}
    assert len(jd.__all__) == len(set(jd.__all__))
    assert set(jd.__all__) == bound


def test_every_api_block_resolves():
    for name in sorted(_documented()):
        _resolve(name)  # AttributeError names the block that points nowhere


def test_api_reference_documents_every_public_name():
    """Every name of `jaxdrill.__all__` and every public name of each subpackage has its
    `:::` block, under the subpackage's name or, for a re-exported object, under `jaxdrill`."""
    documented = _documented()
    missing = [f"jaxdrill.{n}" for n in jd.__all__
               if f"jaxdrill.{n}" not in documented
               and not any(f"jaxdrill.{s}.{n}" in documented for s in SUBPACKAGES)]
    for sub in SUBPACKAGES:
        mod = importlib.import_module(f"jaxdrill.{sub}")
        for n in _public(mod):
            if f"jaxdrill.{sub}.{n}" in documented:
                continue
            if f"jaxdrill.{n}" in documented and getattr(jd, n, None) is getattr(mod, n):
                continue
            missing.append(f"jaxdrill.{sub}.{n}")
    assert not missing, "public names without an API entry (docs/api/*.md): " + ", ".join(missing)


def test_cli_page_is_current():
    """docs/api/cli.md is what `python docs/cli_page.py` writes from the parsers (rerun it
    after a change of an option or its help)."""
    spec = importlib.util.spec_from_file_location("docs_cli_page", DOCS / "cli_page.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert (DOCS / "api" / "cli.md").read_text() == mod.render(), "run python docs/cli_page.py"


def _nav_pages() -> list[str]:
    text = (ROOT / "mkdocs.yml").read_text()
    nav = text[text.index("\nnav:"):text.index("\nplugins:")]
    return re.findall(r":\s*([\w./-]+\.md)\s*$", nav, flags=re.M)


def test_every_page_is_in_the_navigation():
    pages = sorted(str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md"))
    nav = _nav_pages()
    assert sorted(nav) == pages, (sorted(set(pages) - set(nav)), sorted(set(nav) - set(pages)))


def test_pages_link_within_the_site():
    """A page's relative link stays inside docs/ and names an existing file (files elsewhere
    in the repository are named as `code`, not linked: the site does not hold them)."""
    bad = []
    for page in sorted(DOCS.rglob("*.md")):
        text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if re.match(r"[a-z]+:", target) or target.startswith("#"):
                continue
            path = (page.parent / target.split("#")[0]).resolve()
            if DOCS.resolve() not in path.parents or not path.exists():
                bad.append(f"{page.relative_to(ROOT)}: {target}")
    assert not bad, bad


def test_readme_links_exist():
    """The README (read on GitHub) links into docs/ and the notebooks by relative paths."""
    text = (ROOT / "README.md").read_text()
    targets = re.findall(r"\]\(([^)\s]+)\)", text) + re.findall(r'src="([^"]+)"', text)
    bad = [t for t in targets if not re.match(r"[a-z]+:", t) and not t.startswith("#")
           and not (ROOT / t.split("#")[0]).exists()]
    assert not bad, bad


def test_front_page_has_no_dates_and_nothing_points_outside():
    """The README carries no dates (measurements carry theirs in docs/data/), and no page
    points at a folder outside the repository."""
    readme = (ROOT / "README.md").read_text()
    assert not re.findall(r"\b20\d\d-\d\d-\d\d\b", readme)
    for page in [ROOT / "README.md", ROOT / "mkdocs.yml", *DOCS.rglob("*.md")]:
        assert "../shared" not in page.read_text(), page
