"""The web viewer at `GET /`, driven in headless Chromium through Playwright: the frame it shows is the
API's frame for its controls, and reflection modes, time, the probe panel, the keyboard shortcuts and
error messages do what the page says. Screenshots go to test-artifacts/viewer/."""

from __future__ import annotations

import base64
import io
import json
import os
import zipfile

import numpy as np
import pytest

from .support import CHROMIUM, CHROMIUM_FLAGS, REPO_ROOT, decode, needs_chromium, open_stage, project, world_position

ARTIFACTS = REPO_ROOT / "test-artifacts" / "viewer"
WIDTH, HEIGHT, PROBE_SIZE = 320, 180, 32
SMALL = f"width={WIDTH}&height={HEIGHT}&probe_size={PROBE_SIZE}"
WAIT_MS = 60_000
FACE_CELLS = {"py": (1, 0), "nx": (0, 1), "nz": (1, 1), "px": (2, 1), "pz": (3, 1), "ny": (1, 2)}  # (column, row)


@pytest.fixture(scope="module")
def browser_context(tmp_path_factory):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        # Persistent: its own profile folder, as DESIGN.md's --user-data-dir. bypass_csp lets Playwright
        # evaluate its helpers in the page, whose policy allows only its own scripts.
        context = playwright.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")), executable_path=str(CHROMIUM), headless=True,
            args=CHROMIUM_FLAGS, viewport={"width": 1400, "height": 1000}, bypass_csp=True)
        try:
            yield context
        finally:
            context.close()


class FrameTraffic:
    """Frame requests as the browser sends them: how many were open at once, and the last answer."""

    def __init__(self, page):
        self.open = 0
        self.most_open = 0
        self.sent = 0
        self.last_timing = None
        page.on("request", self._sent)
        page.on("requestfinished", self._finished)
        page.on("requestfailed", self._finished)

    @staticmethod
    def is_frame(request) -> bool:
        return "/frame.png?" in request.url

    def _sent(self, request):
        if self.is_frame(request):
            self.sent += 1
            self.open += 1
            self.most_open = max(self.most_open, self.open)

    def _finished(self, request):
        if self.is_frame(request):
            self.open -= 1
            response = request.response()
            if response is not None and response.ok:
                self.last_timing = response.headers.get("server-timing")


@pytest.fixture
def page(browser_context):
    page = browser_context.new_page()
    page.traffic = FrameTraffic(page)
    script_errors = []
    page.on("pageerror", lambda error: script_errors.append(str(error)))
    yield page
    page.close()
    assert not script_errors, f"the page threw: {script_errors}"


def open_viewer(page, api, query: str, **expected):
    page.goto(f"{api.base_url}/?{query}")
    wait_for_frame(page, **expected)


def wait_for_frame(page, **expected):
    """Until the page shows a finished frame whose request had these query values."""
    page.wait_for_function(
        """expected => {
            const figure = document.getElementById("frame-figure");
            const image = document.getElementById("frame");
            if (figure.dataset.state !== "ready" || image.hidden || !image.dataset.query) return false;
            const query = new URLSearchParams(image.dataset.query);
            return Object.entries(expected).every(([name, value]) => query.get(name) === value);
        }""", arg={name: str(value) for name, value in expected.items()}, timeout=WAIT_MS)


def image_pixels(page, selector: str) -> np.ndarray:
    """The element's image as the page decoded it (a canvas at its natural size), RGBA in 0..1."""
    data_url = page.eval_on_selector(selector, """image => {
        const canvas = document.createElement("canvas");
        [canvas.width, canvas.height] = [image.naturalWidth, image.naturalHeight];
        canvas.getContext("2d").drawImage(image, 0, 0);
        return canvas.toDataURL("image/png");
    }""")
    pixels = decode(base64.b64decode(data_url.split(",", 1)[1]), ".png").pixels
    assert pixels.shape[2] == 4
    return pixels


def shown_query(page) -> str:
    return page.get_attribute("#frame", "data-query")


def block(pixels: np.ndarray, column: float, row: float, half: int) -> np.ndarray:
    c, r = int(column), int(row)
    return pixels[r - half:r + half + 1, c - half:c + half + 1, :3]


def test_page_and_its_files_are_served_with_a_strict_policy(api):
    page = api.get("/")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    policy = page.headers["content-security-policy"]
    assert "default-src 'none'" in policy and "script-src 'self'" in policy and "connect-src 'self'" in policy
    for src in ('src="/static/viewer.js"', 'href="/static/viewer.css"', 'href="/static/favicon.svg"'):
        assert src in page.text
    assert "http://" not in page.text and "https://" not in page.text
    for name, media_type in (("viewer.js", "text/javascript"), ("viewer.css", "text/css"),
                             ("favicon.svg", "image/svg+xml")):
        answer = api.get(f"/static/{name}")
        assert answer.status_code == 200 and answer.headers["content-type"].startswith(media_type), name
    for name in ("nothing.js", "..%2Fmain.py", ".hidden.js", "viewer.py"):
        answer = api.get(f"/static/{name}")
        assert answer.status_code == 404 and answer.json()["error"] == "not_found", name


@needs_chromium
def test_shown_frame_is_the_apis_and_reflection_modes_change_the_sphere(api, page):
    """In `sky` mode mirror_room's sphere reflects the outside dome (dim magenta); in `parallax` it shows
    the room's walls. The page's pixels equal the API's PNG for the query it sent; only the sphere changes."""
    open_viewer(page, api, f"scene=mirror_room&{SMALL}&reflections=sky", reflections="sky")
    sky = image_pixels(page, "#frame")
    assert sky.shape[:2] == (HEIGHT, WIDTH)
    direct = api.get(f"/v1/scenes/mirror_room/frame.png?{shown_query(page)}")
    assert direct.status_code == 200, direct.text
    assert np.abs(sky[..., :3] - decode(direct.content, ".png").pixels[..., :3]).max() <= 1 / 255

    page.select_option("#reflections", "parallax")
    wait_for_frame(page, reflections="parallax")
    assert "reflections=sky" not in page.url
    parallax = image_pixels(page, "#frame")

    stage = open_stage("mirror_room")
    centre = np.array(world_position(stage, "/World/MirrorSphere"))
    column, row = project(stage, centre, WIDTH, HEIGHT)
    radius_px = abs(project(stage, centre + (0, 0.8, 0), WIDTH, HEIGHT)[1] - row)  # the sphere's radius is 0.8
    sphere_sky, sphere_parallax = block(sky, column, row, 6), block(parallax, column, row, 6)
    red, green, blue = sphere_sky.reshape(-1, 3).mean(axis=0)
    assert green < 0.5 * min(red, blue), f"sky mode should show the magenta dome: {red, green, blue}"
    assert np.abs(sphere_parallax - sphere_sky).mean() > 0.1
    # Away from the sphere only the walls' faint (F0 = 0.04) reflection of the dome changes.
    away = np.ones((HEIGHT, WIDTH), bool)
    margin = int(1.3 * radius_px)
    away[int(row) - margin:int(row) + margin, int(column) - margin:int(column) + margin] = False
    change = np.abs(parallax[..., :3] - sky[..., :3])[away]
    assert change.mean() < 0.01 and change.max() < 0.03, f"mean {change.mean():.4f}, max {change.max():.4f}"

    # A placement aid is the renderer's debug view, asked for in the frame request.
    page.select_option("#debug", "weights")
    wait_for_frame(page, debug="weights", reflections="parallax")
    weights = image_pixels(page, "#frame")
    direct = api.get(f"/v1/scenes/mirror_room/frame.png?{shown_query(page)}")
    assert np.abs(weights[..., :3] - decode(direct.content, ".png").pixels[..., :3]).max() <= 1 / 255
    assert np.abs(weights[..., :3] - parallax[..., :3]).mean() > 0.05


@needs_chromium
def test_time_slider_and_playback_change_the_frame_one_request_at_a_time(api, page):
    """reflections_showcase's mirror sphere orbits: moving the slider from 0 to 6 changes the pixels at its
    centre at both times (read from the stage) but not the sky corner. Playing advances time by the scene's
    frame rate from the wall clock while never more than one frame request is open."""
    open_viewer(page, api, f"scene=reflections_showcase&{SMALL}", time=0)
    first = image_pixels(page, "#frame")
    page.focus("#time")
    for _ in range(6):
        page.keyboard.press("ArrowRight")
    wait_for_frame(page, time=6)
    assert page.input_value("#time") == "6" and page.inner_text("#time-readout") == "t = 6 / 47"
    assert "time=6" in page.url
    later = image_pixels(page, "#frame")

    stage = open_stage("reflections_showcase")
    for time_code in (0, 6):
        centre = world_position(stage, "/World/Spheres/MirrorOrbit/MirrorSphere", time_code)
        column, row = project(stage, centre, WIDTH, HEIGHT, time_code)
        moved = np.abs(block(later, column, row, 1) - block(first, column, row, 1)).mean()
        assert moved > 0.05, f"nothing changed at the sphere's centre for t = {time_code}"
    assert np.abs(later[:4, :4, :3] - first[:4, :4, :3]).max() <= 2 / 255

    fps = api.get("/v1/scenes/reflections_showcase").json()["fps"]
    sent_before = page.traffic.sent
    # play for a second and pause, timed in the page: the round trips of separate clicks would add
    # the machine's load to the interval
    pressed, elapsed = page.evaluate("""async () => {
        const play = document.getElementById("play");
        const started = performance.now();
        play.click();
        const pressed = play.getAttribute("aria-pressed");
        await new Promise(resolve => setTimeout(resolve, 1000));
        play.click();
        return [pressed, (performance.now() - started) / 1000];
    }""")
    assert pressed == "true"
    assert page.get_attribute("#play", "aria-pressed") == "false"
    start, end = api.get("/v1/scenes/reflections_showcase").json()["time_range"]
    frame_count = int(end - start) + 1  # playback wraps from the last time code to the first
    advanced = (int(page.input_value("#time")) - 6) % frame_count
    expected = elapsed * fps
    assert expected < frame_count, "the check below assumes less than one loop"
    assert 0.5 * expected <= advanced <= expected + 1, f"{advanced} time codes in {elapsed:.2f} s"
    assert page.traffic.sent - sent_before <= advanced + 1
    assert page.traffic.most_open == 1


@needs_chromium
def test_probe_panel_bakes_and_shows_the_six_faces_as_a_cross(api, page):
    """Opening the panel bakes /World/RoomProbe as a PNG cross: 4N × 3N with N the chosen face size, the
    six cells opaque and showing their walls' colours, the unused cells transparent, the same pixels as
    the bake's cross.png, and download links that answer. The timing panel shows the frame's phases."""
    open_viewer(page, api, f"scene=mirror_room&{SMALL}")
    assert page.eval_on_selector_all("#probe option", "options => options.map(o => o.value)") == ["/World/RoomProbe"]
    page.click("#probe-panel summary")
    page.select_option("#bake-size", str(PROBE_SIZE))
    page.wait_for_function("""size => document.getElementById("probe-panel").dataset.state === "ready"
                                      && document.getElementById("cross").dataset.faceSize === size""",
                           arg=str(PROBE_SIZE), timeout=WAIT_MS)
    size = page.eval_on_selector("#cross", "image => [image.naturalWidth, image.naturalHeight]")
    assert size == [4 * PROBE_SIZE, 3 * PROBE_SIZE]
    assert page.locator(".cross-labels span").all_inner_texts() == ["+Y py", "−X nx", "−Z nz", "+X px", "+Z pz",
                                                                     "−Y ny"]
    cross = image_pixels(page, "#cross")
    n = PROBE_SIZE
    for column in range(4):
        for row in range(3):
            alpha = cross[row * n:(row + 1) * n, column * n:(column + 1) * n, 3]
            expected = 1.0 if (column, row) in FACE_CELLS.values() else 0.0
            assert np.all(alpha == expected), f"cell ({column}, {row}) alpha {alpha.min()}…{alpha.max()}"
    # Side faces look at the walls at the probe's height: WallPosX red, WallNegX green, WallPosZ blue.
    for face, channel in (("px", 0), ("nx", 1), ("pz", 2)):
        column, row = FACE_CELLS[face]
        rgb = cross[int((row + 0.5) * n), int((column + 0.5) * n), :3]
        assert rgb[channel] > 1.5 * np.delete(rgb, channel).max(), f"{face} centre {rgb}"

    hrefs = page.eval_on_selector_all("#probe-downloads a", "links => links.map(a => a.getAttribute('href'))")
    links = dict(zip(page.locator("#probe-downloads a").all_inner_texts(), hrefs))
    assert set(links) == {"Everything (.zip)", "manifest.json", "cross.png", *(f"{face}.exr" for face in FACE_CELLS)}
    served_cross = api.get(links["cross.png"])
    assert served_cross.status_code == 200
    assert np.array_equal(decode(served_cross.content, ".png").pixels, cross)
    archive = api.get(links["Everything (.zip)"])
    assert archive.status_code == 200
    names = set(zipfile.ZipFile(io.BytesIO(archive.content)).namelist())
    assert {"cross.png", "manifest.json", *(f"{face}.exr" for face in FACE_CELLS)} <= names
    manifest = api.get(links["manifest.json"]).json()
    assert manifest["probe"] == "/World/RoomProbe" and manifest["face_size"] == PROBE_SIZE

    # Timing: a legend entry per render phase with the last frame's Server-Timing numbers, `other` the
    # rest of the total; the bar's segments span 100 %.
    timing = {entry.split(";")[0]: float(entry.split("dur=")[1].split(";")[0])
              for entry in page.traffic.last_timing.split(", ")}
    # Each phase's parts (capture.shadow_maps, shade.opaque, …) follow it and divide its segment.
    phases = ["queue", "load", "animate", "prepare", "capture", "shade", "readback", "encode"]
    expected = {phase: timing[phase] for phase in phases}
    expected["other"] = max(0.0, timing["total"] - sum(expected.values()))
    legend = dict(zip(page.eval_on_selector_all("#timing-legend li", "items => items.map(i => i.dataset.phase || i.dataset.part)"),
                      page.locator("#timing-legend li").all_inner_texts()))
    assert [name for name in legend if "." not in name] == [*phases, "other"]
    assert [name for name in legend if "." in name] == [name for name in timing if "." in name]
    assert {"capture.shadow_maps", "shade.opaque", "shade.resolve"} <= set(legend)
    for phase, value in {**expected, **{name: timing[name] for name in timing if "." in name}}.items():
        number = float(legend[phase].removesuffix(" ms").split()[-1])
        assert number == pytest.approx(value, abs=0.06), f"{legend[phase]!r} vs {value}"
    widths = page.eval_on_selector_all("#timing-bar > .segment", "parts => parts.map(s => parseFloat(s.style.width))")
    assert sum(widths) == pytest.approx(100, abs=0.5)
    assert widths[phases.index("shade")] == pytest.approx(100 * timing["shade"] / timing["total"], abs=0.1)
    shade_parts = page.eval_on_selector_all("#timing-bar > .phase-shade > .part", "parts => parts.map(s => parseFloat(s.style.width))")
    shade_sum = sum(timing[name] for name in timing if name.startswith("shade."))
    assert sum(shade_parts) == pytest.approx(100 * shade_sum / timing["shade"], abs=0.5)
    assert sum(shade_parts) == pytest.approx(100, abs=10.0)  # the parts cover the phase (a small frame: 10 %)
    page.wait_for_function("""[...document.querySelectorAll("#stats-table th[scope=row]")]
                              .some(header => header.textContent === "shade")""", timeout=WAIT_MS)

    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "viewer.png"), full_page=True)


@needs_chromium
def test_keyboard_shortcuts_set_lighting_and_step_reflection_modes(api, page):
    """L → lighting `lights`, M → `lights+probes`, R → the next reflection mode (none → sky → probes →
    parallax → none); the controls, the URL and the frame request follow. Typing in a text field is no
    shortcut."""
    open_viewer(page, api, f"scene=mirror_room&{SMALL}")
    assert page.input_value("#lighting") == "lights" and page.input_value("#reflections") == "parallax"
    page.keyboard.press("m")
    assert page.input_value("#lighting") == "lights+probes"
    wait_for_frame(page, lighting="lights+probes")
    page.keyboard.press("L")
    assert page.input_value("#lighting") == "lights"
    for mode in ("none", "sky", "probes", "parallax", "none"):
        page.keyboard.press("r")
        assert page.input_value("#reflections") == mode
    assert "reflections=none" in page.url
    wait_for_frame(page, lighting="lights", reflections="none")

    page.click("#probe-panel summary")  # a shortcut still works with focus on a control
    page.keyboard.press("r")
    assert page.input_value("#reflections") == "sky"
    page.click(".connection summary")
    page.click("#api-key")
    page.keyboard.type("rm")
    assert page.input_value("#reflections") == "sky" and page.input_value("#lighting") == "lights"
    page.fill("#api-key", "")
    wait_for_frame(page, reflections="sky")
    assert page.traffic.most_open == 1


@needs_chromium
def test_errors_from_the_api_are_shown_in_words(api, page):
    """A scene that does not exist (?scene=nope) and a frame the server refuses (413, too wide) show the
    API's own detail with a sentence and the status, and a placeholder instead of a blank frame."""
    page.goto(f"{api.base_url}/?scene=nope")
    page.wait_for_selector("#frame-error:not([hidden])", timeout=WAIT_MS)
    missing = api.get("/v1/scenes/nope")
    assert missing.status_code == 404
    message = page.inner_text("#frame-error")
    assert "Scene “nope”: not found." in message
    assert missing.json()["detail"] in message and "HTTP 404 · not_found" in message
    assert page.is_hidden("#frame") and "could not be loaded" in page.inner_text("#frame-placeholder")
    assert page.input_value("#scene") == "nope" and page.is_disabled("#reflections")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "missing-scene.png"))

    page.select_option("#scene", "mirror_room")
    wait_for_frame(page)
    assert page.is_hidden("#frame-error") and page.is_enabled("#reflections")

    too_wide = "scene=mirror_room&width=20000&height=180&probe_size=32"
    refused = api.get(f"/v1/scenes/mirror_room/frame.png?{too_wide.split('&', 1)[1]}")
    assert refused.status_code == 413
    page.goto(f"{api.base_url}/?{too_wide}")
    page.wait_for_function("document.getElementById('frame-figure').dataset.state === 'error'", timeout=WAIT_MS)
    message = page.inner_text("#frame-error")
    assert "Frame: too large for this server." in message and refused.json()["detail"] in message
    assert "HTTP 413 · too_large" in message
    assert page.is_visible("#frame-placeholder")



@needs_chromium
@pytest.mark.server_control
def test_api_key_entered_in_the_page_unlocks_the_api(start_server, page):
    """On a server with an API key the page says that one is needed; once it is entered under Connection,
    scenes and frames load with it (the page itself needs no key)."""
    key = "k3y-" + os.urandom(8).hex()
    server = start_server(api_key=key)
    page.goto(f"{server.url}/?scene=mirror_room&{SMALL}")
    page.wait_for_selector("#frame-error:not([hidden])", timeout=WAIT_MS)
    message = page.inner_text("#frame-error")
    assert "this server needs an API key (enter it under Connection)" in message and "HTTP 401" in message
    page.click(".connection summary")
    page.fill("#api-key", key)
    page.press("#api-key", "Enter")
    wait_for_frame(page, width=WIDTH)
    assert page.is_hidden("#frame-error")
    assert "mirror_room" in page.eval_on_selector_all("#scene option", "options => options.map(o => o.value)")


@needs_chromium
def test_first_screen_is_the_showcase_with_the_servers_exposure_range(api, page):
    """With no scene in the link the page opens on reflections_showcase; the exposure inputs take the
    minimum and maximum of the server's schema; `boxes` on a scene whose probes are all automatic says
    in the page why it draws nothing."""
    open_viewer(page, api, SMALL)
    assert page.input_value("#scene") == "reflections_showcase"
    assert "reflections_showcase" in page.inner_text("#frame-caption")
    schema = api.get("/openapi.json").json()["components"]["schemas"]
    for selector, model in (("#exposure", "RenderRequest"), ("#bake-exposure", "BakeRequest")):
        exposure = schema[model]["properties"]["exposure"]
        limits = page.eval_on_selector(selector, "input => [Number(input.min), Number(input.max)]")
        assert limits == [exposure["minimum"], exposure["maximum"]], selector
    assert page.is_hidden("#debug-note")
    page.select_option("#debug", "boxes")
    wait_for_frame(page, debug="boxes")
    assert page.is_visible("#debug-note") and "automatic" in page.inner_text("#debug-note")
    page.select_option("#debug", "")
    wait_for_frame(page, reflections="parallax")
    page.wait_for_function("!document.getElementById('frame').dataset.query.includes('debug')", timeout=WAIT_MS)
    assert page.is_hidden("#debug-note")


@needs_chromium
def test_a_frame_in_flight_counts_its_time_and_the_caption_stays_with_the_frame_shown(api, page):
    """While a frame request is held the page shows the time it has taken against the last frame's, and
    the caption still describes the frame on screen; when the answer arrives both follow it."""
    open_viewer(page, api, f"scene=mirror_room&{SMALL}", reflections="parallax")
    assert "reflections parallax" in page.inner_text("#frame-caption") and page.is_hidden("#frame-elapsed")
    held = []
    page.route("**/frame.png?*", lambda route: held.append(route))
    page.select_option("#reflections", "sky")
    page.wait_for_function("""() => {
        const elapsed = document.getElementById("frame-elapsed");
        return !elapsed.hidden && /Rendering… 0\\.[3-9] s \\(last frame [\\d.]+ ms\\)/.test(elapsed.textContent);
    }""", timeout=WAIT_MS)
    assert len(held) == 1 and "reflections=sky" in held[0].request.url
    assert "reflections parallax" in page.inner_text("#frame-caption")
    assert page.get_attribute("#frame-figure", "data-state") == "loading"
    held[0].continue_()
    page.unroute("**/frame.png?*")
    wait_for_frame(page, reflections="sky")
    assert "reflections sky" in page.inner_text("#frame-caption") and page.is_hidden("#frame-elapsed")


DROPPED_SCENE = """#usda 1.0
(
    startTimeCode = 0
    endTimeCode = 24
    upAxis = "Y"
)

def Xform "World"
{
    def Cube "Box"
    {
        double size = 1
        double3 xformOp:translate.timeSamples = {0: (0, 0, 0), 24: (1, 0, 0)}
        uniform token[] xformOpOrder = ["xformOp:translate"]
    }

    def BasisCurves "Hair"
    {
        int[] curveVertexCounts = [2]
        point3f[] points = [(0, 0, 0), (0, 1, 0)]
    }
}
"""


@needs_chromium
def test_a_scene_dropped_on_the_page_is_uploaded_listed_by_name_and_shown_with_its_warnings(api, page):
    """A .usda dropped on the upload box (a DataTransfer built in the page) is POSTed to /v1/scenes; the
    page lists it by its file name, shows it at the time the previous scene was at (in its range), and
    lists the answer's warnings."""
    open_viewer(page, api, f"scene=reflections_showcase&{SMALL}&time=12", time=12)
    text = DROPPED_SCENE + f"# {os.urandom(8).hex()}\n"
    page.evaluate("""([text, name]) => {
        const transfer = new DataTransfer();
        transfer.items.add(new File([text], name, { type: "application/octet-stream" }));
        document.getElementById("upload-zone").dispatchEvent(
            new DragEvent("drop", { dataTransfer: transfer, bubbles: true, cancelable: true }));
    }""", [text, "dropped_box.usda"])
    page.wait_for_function("document.getElementById('scene').value.startsWith('u-')", timeout=WAIT_MS)
    scene_id = page.input_value("#scene")
    try:
        wait_for_frame(page, time=12)
        assert page.inner_text("#frame-caption").startswith(f"{scene_id} · t = 12 · ")
        label = page.eval_on_selector("#scene", "select => select.selectedOptions[0].textContent")
        assert label == f"dropped_box.usda ({scene_id})"
        page.wait_for_selector("#upload-warnings:not([hidden])", timeout=WAIT_MS)
        warnings = page.locator("#upload-warnings li").all_inner_texts()
        assert any(line.startswith("/World/Hair: prim-type: ") for line in warnings), warnings
        assert "dropped_box.usda uploaded as " + scene_id in page.inner_text("#upload-status")
        assert page.input_value("#time") == "12"
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / "upload.png"))
    finally:
        api.delete(f"/v1/scenes/{scene_id}")


@needs_chromium
def test_the_bake_panels_layout_format_and_preset_reach_the_api(api, page):
    """The panel's layout, format and preset are the bake request's; an EXR-only layout turns PNG off;
    a bake without a PNG cross shows its files as links and no cross."""
    open_viewer(page, api, f"scene=mirror_room&{SMALL}")
    bodies = []
    page.on("request", lambda request: bodies.append(json.loads(request.post_data))
            if request.method == "POST" and request.url.endswith("/v1/bakes") else None)
    page.click("#probe-panel summary")
    page.wait_for_function("document.getElementById('probe-panel').dataset.state === 'ready'", timeout=WAIT_MS)
    assert (bodies[-1]["layout"], bodies[-1]["format"], bodies[-1]["preset"]) == ("cross", "png", "raw")
    page.select_option("#bake-layout", "latlong")
    assert page.input_value("#bake-format") == "exr" and page.is_disabled("#bake-format option[value=png]")
    page.select_option("#bake-layout", "faces")
    assert page.is_enabled("#bake-format option[value=png]")
    page.select_option("#bake-preset", "three")
    page.wait_for_function("""() => document.getElementById("probe-panel").dataset.state === "ready"
                               && document.getElementById("cross-figure").hidden""", timeout=WAIT_MS)
    assert (bodies[-1]["layout"], bodies[-1]["format"], bodies[-1]["preset"]) == ("faces", "exr", "three")
    assert {"latlong", "faces"} <= {body["layout"] for body in bodies}
    page.wait_for_function("""() => [...document.querySelectorAll("#probe-downloads a")]
                               .some(link => link.textContent === "px.exr")""", timeout=WAIT_MS)
