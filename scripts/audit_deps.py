"""The dependency audit of ``make lint``: pip-audit on the Python environment, npm audit on the
two web projects (web/, web/app/).

Both need advisory data from the network (pip-audit: PyPI's vulnerability data; npm audit: the
npm registry's advisory endpoint). Where that cannot be reached -- offline, or behind a mirror that
has no advisory data (then pip-audit calls every package "not found on PyPI" and npm's endpoint
answers an error) -- the audit says so and is skipped: lint does not fail offline. An audit that
ran and found a known vulnerability (npm: high or critical) fails.

    python scripts/audit_deps.py
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
NPM_DIRS = ("web", "web/app")


def pip_audit() -> bool:
    """True unless a vulnerability was found."""
    try:
        r = subprocess.run([sys.executable, "-m", "pip_audit", "-f", "json", "--progress-spinner", "off",
                            "--skip-editable"], capture_output=True, text=True, timeout=300)
    except subprocess.TimeoutExpired:
        print("audit: pip-audit timed out reaching its advisory data: skipped", file=sys.stderr)
        return True
    if "No module named pip_audit" in r.stderr:
        print("audit: pip-audit is not installed (pip install -e '.[dev]'): skipped", file=sys.stderr)
        return True
    try:
        deps = json.loads(r.stdout or "{}").get("dependencies", [])
    except json.JSONDecodeError:
        deps = []
    audited = [d for d in deps if "skip_reason" not in d]
    if not audited:
        why = (deps[0]["skip_reason"] if deps else (r.stderr.strip().splitlines() or ["no answer"])[-1])[:160]
        print(f"audit: pip-audit could not reach advisory data ({why}): skipped", file=sys.stderr)
        return True
    bad = [d for d in audited if d.get("vulns")]
    for d in bad:
        ids = ", ".join(v["id"] for v in d["vulns"])
        print(f"audit: {d['name']} {d['version']}: {ids}", file=sys.stderr)
    print(f"audit: pip-audit checked {len(audited)} of {len(deps)} packages: {len(bad)} with known vulnerabilities")
    return not bad


def npm_audit(folder: Path) -> bool:
    """True unless a high or critical vulnerability was found in ``folder``'s dependencies."""
    if shutil.which("npm") is None:
        print("audit: npm is not installed: npm audit skipped", file=sys.stderr)
        return True
    try:
        r = subprocess.run(["npm", "audit", "--json", "--omit=dev"], cwd=folder, capture_output=True, text=True,
                           timeout=120)
    except subprocess.TimeoutExpired:
        print(f"audit: npm audit ({folder.name}) timed out: skipped", file=sys.stderr)
        return True
    try:
        out = json.loads(r.stdout or "{}")
    except json.JSONDecodeError:
        out = {}
    if "error" in out or "metadata" not in out:
        lines = [x for x in r.stderr.splitlines() if "audit" in x.lower()] or r.stderr.splitlines() or ["no answer"]
        why = (out.get("error") or {}).get("summary") or lines[0]
        print(f"audit: npm audit ({folder.relative_to(REPO)}) could not reach advisory data ({why[:160]}): skipped",
              file=sys.stderr)
        return True
    counts = out["metadata"].get("vulnerabilities", {})
    severe = int(counts.get("high", 0)) + int(counts.get("critical", 0))
    print(f"audit: npm audit ({folder.relative_to(REPO)}): {counts}")
    return severe == 0


def main() -> int:
    ok = pip_audit()
    for d in NPM_DIRS:
        ok = npm_audit(REPO / d) and ok
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
