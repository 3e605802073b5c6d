"""The built viewer committed in src/heritage_nerf/viewer/static is the build of web/ as it is now
(the hash vite.config.mjs records in build-info.json), and its dependencies are pinned."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
WEB = REPO / "web"
STATIC = REPO / "src" / "heritage_nerf" / "viewer" / "static"
TOP = ["index.html", "package.json", "package-lock.json", "tsconfig.json", "vite.config.mjs"]


def source_hash() -> tuple[str, list[str]]:
    """Same as sourceHash() in web/vite.config.mjs."""
    files = sorted(TOP + [p.relative_to(WEB).as_posix() for p in (WEB / "src").rglob("*") if p.is_file()])
    h = hashlib.sha256()
    for f in files:
        h.update(f.encode())
        h.update(b"\0")
        h.update((WEB / f).read_bytes())
        h.update(b"\0")
    return h.hexdigest(), files


def test_build_is_current():
    info = json.loads((STATIC / "build-info.json").read_text())
    digest, files = source_hash()
    assert info["files"] == files, "web/ has new or removed files: run 'npm run build' in web/"
    assert info["source_sha256"] == digest, "web/ changed since the last build: run 'npm run build' in web/"


def test_versions_are_pinned_and_locked():
    pkg = json.loads((WEB / "package.json").read_text())
    lock = json.loads((WEB / "package-lock.json").read_text())
    for name, version in {**pkg["dependencies"], **pkg["devDependencies"]}.items():
        assert version[0].isdigit(), f"{name} {version} is not an exact version"
        assert lock["packages"][f"node_modules/{name}"]["version"] == version
    assert "three" in pkg["dependencies"]


def test_built_files_are_small():
    total = sum(p.stat().st_size for p in STATIC.rglob("*") if p.is_file())
    assert total < 1_500_000, f"the built viewer is {total / 1e6:.2f} MB"
