"""SPEC §2: every prim, input or value the loader skips or approximates is one warning per (prim,
feature), listed by info and counted in a frame's stats; SPEC §5: --purposes chooses the purposes drawn."""

from __future__ import annotations

from pathlib import Path

import pytest
from pxr import Gf

from renderer.errors import BadOption
from renderer.options import RenderOptions
from renderer.scene.materials import CLEARCOAT_NOTE
from renderer.scene.stage import open_scene
from renderer.scene.types import Warnings
from usd_builders import camera, new_stage, quad

SKIPPED = Path(__file__).resolve().parents[1] / "api_tests" / "scenes" / "skipped_features.usda"  # uploaded by api_tests too
EXPECTED = {
    ("/World/Missing", "asset"),
    ("/World/Disk", "light"),
    ("/World/Subdivided", "subdivision"),
    ("/World/Skinned", "skinning"),
    ("/World/Looks/Bumpy/Surface", "shader-input"),
    ("/World/Looks/Mtlx", "shader"),
    ("/World/Hair", "prim-type"),
    ("/World/Gadget", "prim-type"),
    ("/World/Board", "draw-mode"),
    ("/World/FlatNormals", "normals"),
}


def test_each_skipped_feature_is_one_warning_in_info():
    warnings = open_scene(str(SKIPPED)).info()["warnings"]
    assert {(w["prim"], w["feature"]) for w in warnings} == EXPECTED
    assert len(warnings) == len(EXPECTED)
    details = {w["feature"]: w["detail"] for w in warnings}
    assert details["subdivision"] == "catmullClark drawn as its cage"
    # opacityThreshold 0: its default; clearcoat is drawn, approximated
    assert details["shader-input"] == f"inputs:displacement ignored; {CLEARCOAT_NOTE}"
    assert "ND_gltf_pbr_surfaceshader" in details["shader"]  # a MaterialX surface the mapping does not cover


def test_warnings_are_kept_once_per_prim_and_feature():
    warnings = Warnings()
    warnings.add("/A", "primvar", "first")
    warnings.add("/A", "primvar", "second")
    warnings.add("/A", "normals", "third")
    assert [w.line for w in warnings] == ["/A: primvar: first", "/A: normals: third"]


@pytest.mark.gl
def test_a_frame_counts_the_warnings_in_its_stats(engine):
    stats = engine.render(str(SKIPPED), RenderOptions(width=32, height=18, reflections="none", msaa=1)).stats
    assert stats["warnings"] == len(EXPECTED)


def purposes_scene(tmp_path) -> str:
    """A red proxy quad on the left and a green guide quad on the right, nothing else drawn."""
    stage = new_stage(tmp_path / "purposes.usda")
    camera(stage, "/World/Camera", (0, 0, 6))
    for name, x, purpose, colour in (("Proxy", -1.2, "proxy", (1, 0, 0)), ("Guide", 1.2, "guide", (0, 1, 0))):
        mesh = quad(stage, f"/World/{name}", (x, 0, 0), 1.0)
        mesh.CreatePurposeAttr(purpose)
        mesh.CreateDisplayColorAttr([Gf.Vec3f(*colour)])
    stage.Save()
    return str(tmp_path / "purposes.usda")


@pytest.mark.gl
def test_purposes_choose_what_is_drawn(engine, tmp_path):
    scene = purposes_scene(tmp_path)

    def render(*purposes):
        options = RenderOptions(width=64, height=36, reflections="none", msaa=1, tonemap="none")
        if purposes:
            options.purposes = purposes
        result = engine.render(scene, options)
        return result.image[18, 16, :3], result.image[18, 48, :3], result.stats["triangles"]

    left, right, triangles = render()
    assert triangles == 0 and left.tolist() == right.tolist()  # the fallback environment only
    left, right, triangles = render("default", "render", "proxy")
    assert triangles == 2 and left[0] > 2 * left[1] and right.tolist() != left.tolist()
    left, right, triangles = render("guide", "default")
    assert triangles == 2 and right[1] > 2 * right[0]
    assert open_scene(scene).info(purposes=("default", "proxy", "guide"))["triangles"] == 4


def test_bad_purposes_are_refused():
    for purposes in ((), ("default", "hidden"), "default"):
        with pytest.raises(BadOption, match="purposes"):
            RenderOptions(purposes=purposes).validate()
    assert RenderOptions(purposes=["proxy", "default", "proxy"]).validate().purposes == ("default", "proxy")


@pytest.mark.gl
def test_a_side_from_the_cameras_aspect_is_checked_against_the_limit(engine, tmp_path):
    from renderer.errors import TooLarge

    scene = purposes_scene(tmp_path)
    engine.max_width = 100
    try:
        with pytest.raises(TooLarge, match=r"image 107×60 is larger than the limit 100×16384"):
            engine.render(scene, RenderOptions(height=60))
        assert engine.render(scene, RenderOptions(height=56, reflections="none", msaa=1)).image.shape[:2] == (56, 100)
    finally:
        engine.max_width = 16384
