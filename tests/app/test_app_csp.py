"""The platform app passes its own Content-Security-Policy in a real Chromium: the page loads,
renders its project list and reports no CSP violation (tests/server/test_security.py checks the
header itself)."""

from __future__ import annotations

VIOLATIONS = """
window.__csp = [];
document.addEventListener('securitypolicyviolation',
  (e) => window.__csp.push(e.violatedDirective + ' ' + e.blockedURI));
"""


def test_the_app_runs_under_its_csp(browser, app_server):
    import httpx

    r = httpx.get(app_server.url + "/")
    csp = r.headers["content-security-policy"]
    assert "script-src 'self'" in csp and "frame-ancestors 'self'" in csp
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    page.add_init_script(VIOLATIONS)
    console: list[str] = []
    page.on("console", lambda m: console.append(m.text))
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    pid = None
    try:
        page.goto(app_server.url + "/#/")
        page.wait_for_selector("#root *", timeout=30_000)
        page.wait_for_timeout(500)
        assert page.evaluate("window.__csp") == [], page.evaluate("window.__csp")
        with app_server.client() as c:  # the viewer page too (its WebGL set-up; no asset yet: its message)
            pid = c.post("/api/projects", json={"title": "csp"}).json()["id"]
        page.goto(f"{app_server.url}/#/projects/{pid}/viewer")
        page.wait_for_timeout(1500)
        assert page.evaluate("window.__csp") == [], page.evaluate("window.__csp")
        assert not [c for c in console if "Content Security Policy" in c], console
        assert not errors, errors
    finally:
        page.close()
        if pid is not None:  # the server is shared: the projects page test expects none
            with app_server.client() as c:
                c.delete(f"/api/projects/{pid}")
