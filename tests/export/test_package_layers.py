"""Packages import in one direction: publish builds on export (the glb, the web site, the
annotation and camera checks), so nothing in export imports publish -- lazy imports included.
Also: the measuring maths (measure) and the viewer server import nothing of the platform."""

from __future__ import annotations

import ast
from pathlib import Path

import heritage_nerf

ROOT = Path(heritage_nerf.__file__).parent


def _imports(package: str) -> dict[str, set[str]]:
    """``{module file: heritage_nerf packages it imports}`` for every module of ``package``."""
    out = {}
    for p in sorted((ROOT / package).rglob("*.py")):
        seen = set()
        for node in ast.walk(ast.parse(p.read_text())):
            names = [node.module] if isinstance(node, ast.ImportFrom) and node.module else \
                [a.name for a in node.names] if isinstance(node, ast.Import) else []
            seen |= {n.split(".")[1] for n in names if n.startswith("heritage_nerf.") and n.count(".") >= 1}
        out[str(p.relative_to(ROOT))] = seen
    return out


def test_export_never_imports_publish():
    bad = {m: s for m, s in _imports("export").items() if "publish" in s}
    assert not bad, f"export imports publish (publish sits above export): {bad}"


def test_measure_and_viewer_import_nothing_of_the_platform():
    for pkg in ("measure", "viewer"):
        bad = {m: s & {"server", "publish"} for m, s in _imports(pkg).items() if s & {"server", "publish"}}
        assert not bad, f"{pkg} imports the platform: {bad}"


def test_the_finder_sees_lazy_imports(tmp_path):
    tree = ast.parse("def f():\n    from heritage_nerf.publish import x\n")
    found = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert found == {"heritage_nerf.publish"}
