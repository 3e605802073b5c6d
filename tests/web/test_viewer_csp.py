"""The viewer (``hnerf view``) passes its Content-Security-Policy in a real Chromium: the page
loads a hand-made asset, draws, and reports no CSP violation; the policy lets any site frame it."""

from __future__ import annotations

VIOLATIONS = """
window.__csp = [];
document.addEventListener('securitypolicyviolation',
  (e) => window.__csp.push(e.violatedDirective + ' ' + e.blockedURI));
"""


def test_the_viewer_runs_under_its_csp(browser, quad_asset):
    import httpx

    from heritage_nerf.viewer import serve

    with serve(quad_asset, "127.0.0.1", 0) as s:
        csp = httpx.get(s.url).headers["content-security-policy"]
        assert "script-src 'self'" in csp and "frame-ancestors *" in csp
        page = browser.new_page(viewport={"width": 256, "height": 256})
        page.add_init_script(VIOLATIONS)
        console: list[str] = []
        page.on("console", lambda m: console.append(m.text))
        try:
            page.goto(s.url + "?ui=0")
            page.evaluate("window.heritageViewer.ready")
            page.wait_for_timeout(300)
            assert page.evaluate("window.__csp") == [], page.evaluate("window.__csp")
            assert not [c for c in console if "Content Security Policy" in c], console
            assert page.locator("canvas").count() == 1
        finally:
            page.close()
