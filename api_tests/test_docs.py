"""The API's docs without internet: `/docs` (Swagger UI) and `/redoc` (ReDoc) load their files from this
server only, and in headless Chromium, under the pages' own Content-Security-Policy and with every
request to another host aborted, both list every operation of /openapi.json. Screenshots go to
test-artifacts/docs/."""

from __future__ import annotations

import re
from urllib.parse import urlsplit

import pytest

from .support import CHROMIUM, CHROMIUM_FLAGS, REPO_ROOT, needs_chromium

ARTIFACTS = REPO_ROOT / "test-artifacts" / "docs"
WAIT_MS = 60_000
DOCS_FILES = {"swagger-ui-bundle.js": "text/javascript", "redoc.standalone.js": "text/javascript",
              "swagger-ui.css": "text/css", "favicon.png": "image/png"}
# Each page and the files its <script src> and <link href> name.
PAGES = {"/docs": {"swagger-ui-bundle.js", "swagger-ui.css", "favicon.png"},
         "/redoc": {"redoc.standalone.js", "favicon.png"}, "/docs/oauth2-redirect": set()}
# ReDoc's sidebar always shows Redocly's logo from their CDN: the pages' policy refuses it in the browser
# (the request never leaves it), and ReDoc then leaves the image out.
REDOCLY_LOGO = "https://cdn.redoc.ly/redoc/logo-mini.svg"


def operations(api) -> list[tuple[str, str]]:
    """(method, path) of every operation in the OpenAPI document, sorted."""
    return sorted((method, path) for path, item in api.get("/openapi.json").json()["paths"].items() for method in item)


def test_docs_pages_reference_only_this_servers_files(api):
    for path, names in PAGES.items():
        page = api.get(path)
        assert page.status_code == 200 and page.headers["content-type"].startswith("text/html"), path
        policy = dict(directive.strip().split(" ", 1) for directive in page.headers["content-security-policy"].split(";"))
        assert policy["default-src"] == "'none'" and policy["connect-src"] == "'self'", path
        assert policy["script-src"].startswith("'self'") and "unsafe" not in policy["script-src"], path
        assert "http://" not in page.text and "https://" not in page.text, path
        references = re.findall(r'<(?:script|link)\b[^>]*\b(?:src|href)="([^"]*)"', page.text)
        assert sorted(references) == sorted(f"/docs/static/{name}" for name in names), path
    assert "'sha256-" in api.get("/docs").headers["content-security-policy"]  # its inline script, by hash
    for name, media_type in DOCS_FILES.items():
        answer = api.get(f"/docs/static/{name}")
        assert answer.status_code == 200 and answer.headers["content-type"].startswith(media_type), name
        assert len(answer.content) > 1000, name
    for name in ("nothing.js", "consts.py", "..%2Fcore.py", "__init__.py"):
        answer = api.get(f"/docs/static/{name}")
        assert answer.status_code == 404 and answer.json()["error"] == "not_found", name
    assert not [path for _, path in operations(api) if path.startswith(("/docs", "/redoc"))]


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        # No bypass_csp: the pages must work under the policy they are served with.
        browser = playwright.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_FLAGS)
        try:
            yield browser
        finally:
            browser.close()


@pytest.fixture
def offline_page(browser, api):
    """A page whose requests to any origin but the server's are aborted; it records those (`aborted`), the
    requests that failed (`failed`) and the errors the page logged or threw (`errors`)."""
    page = browser.new_page(viewport={"width": 1400, "height": 1000})
    server = urlsplit(str(api.base_url))[:2]
    page.aborted, page.failed, page.errors = [], [], []

    def route(route):
        if urlsplit(route.request.url)[:2] == server:
            route.continue_()
        else:
            page.aborted.append(route.request.url)
            route.abort()

    page.route("**/*", route)
    page.on("requestfailed", lambda request: page.failed.append(request.url))
    page.on("console", lambda message: message.type == "error" and page.errors.append(message.text))
    page.on("pageerror", lambda error: page.errors.append(str(error)))
    yield page
    page.close()


@needs_chromium
def test_swagger_ui_lists_every_operation_and_runs_one(api, offline_page):
    """Every operation of /openapi.json has its block, and "Try it out" on GET /v1/scenes shows the API's
    answer: the page fetched it from this server under its policy."""
    page = offline_page
    page.goto(str(api.base_url.join("/docs")))
    page.wait_for_selector(".opblock", timeout=WAIT_MS)
    shown = page.eval_on_selector_all(".opblock", """blocks => blocks.map(block => [
        block.querySelector(".opblock-summary-method").textContent.toLowerCase(),
        block.querySelector(".opblock-summary-path").dataset.path])""")
    assert sorted(map(tuple, shown)) == operations(api)

    scenes = page.locator(".opblock-get", has=page.locator('.opblock-summary-path[data-path="/v1/scenes"]'))
    scenes.locator(".opblock-summary").click()
    scenes.locator(".try-out__btn").click()
    scenes.locator(".execute").click()
    status = scenes.locator(".live-responses-table .response .response-col_status")
    status.wait_for(timeout=WAIT_MS)
    assert status.inner_text().strip() == "200"
    assert "mirror_room" in scenes.locator(".live-responses-table .response .response-col_description").inner_text()
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "swagger-ui.png"))
    assert page.aborted == [] and page.failed == [] and page.errors == []


@needs_chromium
def test_redoc_lists_every_operation(api, offline_page):
    page = offline_page
    page.goto(str(api.base_url.join("/redoc")))
    page.wait_for_selector(".http-verb", timeout=WAIT_MS)
    shown = page.eval_on_selector_all(".http-verb", """verbs => verbs.map(verb => [
        verb.textContent.toLowerCase(), verb.nextElementSibling.textContent])""")
    assert sorted(map(tuple, shown)) == operations(api)
    assert page.locator("img[alt='redocly logo']").count() == 0
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "redoc.png"))
    assert page.aborted == [] and page.failed == [REDOCLY_LOGO]
    assert len(page.errors) == 1 and REDOCLY_LOGO in page.errors[0] and "Content Security Policy" in page.errors[0]
