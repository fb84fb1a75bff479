"""MaterialX materials read from the stage (no GL): `.mtlx` documents referenced, sublayered, in
variants and below other layers, bound as usdMtlx binds them (/MaterialX/Materials/<name>); the
variant a material selects; outputs:surface before outputs:mtlx:surface; what the mapping cannot
draw is a warning naming the node or input."""

from __future__ import annotations

import os

import pytest
from pxr import Sdf, UsdShade

from renderer.errors import InvalidScene
from renderer.scene import open_scene
from tests.mtlx_builders import Link, Network, mtlx_document, usd_network
from tests.usd_builders import new_stage, preview_material, quad

STANDARD = "ND_standard_surface_surfaceshader"
RED = Network(STANDARD, {"base_color": (1.0, 0.0, 0.0), "metalness": 1.0})
BLUE = Network(STANDARD, {"base_color": (0.0, 0.0, 1.0), "specular_roughness": 0.7})
NOISY = Network(STANDARD, {"base": 0.5, "base_color": Link("noise")}, {"noise": ("ND_noise2d_color3", {"amplitude": (1.0, 1.0, 1.0)})})


def scene_with(tmp_path, author, name: str = "scene") -> str:
    """A quad /World/Quad bound to /World/Looks/Look; `author(stage, quad)` adds the material."""
    stage = new_stage(tmp_path / f"{name}.usda")
    mesh = quad(stage, "/World/Quad", (0.0, 0.0, 0.0), 0.5)
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).GetDirectBindingRel().SetTargets(["/World/Looks/Look"])
    author(stage, mesh)
    stage.Save()
    return str(tmp_path / f"{name}.usda")


def material_of(path: str, **kwargs):
    scene = open_scene(path, **kwargs)
    (item,) = scene.evaluate().items
    return item.material, scene.info()["warnings"]


def reference_document(document: str, prim: str = "/World/Looks"):
    return lambda stage, mesh: stage.DefinePrim(prim).GetReferences().AddReference(f"./{document}", "/MaterialX/Materials")


def test_a_referenced_document_binds_as_usd_mtlx_names_it(tmp_path):
    mtlx_document(tmp_path / "looks.mtlx", {"Look": RED, "Other": BLUE})
    material, warnings = material_of(scene_with(tmp_path, reference_document("looks.mtlx")))
    assert (material.path, material.diffuse, material.metallic) == ("/World/Looks/Look", (1.0, 0.0, 0.0), 1.0)
    assert material.roughness == pytest.approx(0.2)  # specular_roughness's default
    assert not warnings


def test_an_opinion_on_a_documents_material_sets_its_input(tmp_path):
    """As with usdMtlx, a surface's inputs are its material's: the referencing layer overrides them."""
    mtlx_document(tmp_path / "looks.mtlx", {"Look": RED})

    def author(stage, mesh):
        reference_document("looks.mtlx")(stage, mesh)
        over = stage.OverridePrim("/World/Looks/Look")
        over.CreateAttribute("inputs:base_color", Sdf.ValueTypeNames.Color3f).Set((0.0, 1.0, 0.0))
        over.CreateAttribute("inputs:specular_roughness", Sdf.ValueTypeNames.Float).Set(0.5)  # unauthored in the document
    material, warnings = material_of(scene_with(tmp_path, author))
    assert (material.diffuse, material.metallic, material.roughness) == ((0.0, 1.0, 0.0), 1.0, 0.5)
    assert not warnings


def test_a_sublayered_document_puts_its_materials_under_materialx(tmp_path):
    mtlx_document(tmp_path / "looks.mtlx", {"Look": BLUE})
    path = scene_with(tmp_path, lambda stage, mesh: (
        stage.GetRootLayer().subLayerPaths.append("./looks.mtlx"),
        UsdShade.MaterialBindingAPI(mesh.GetPrim()).GetDirectBindingRel().SetTargets(["/MaterialX/Materials/Look"])))
    material, warnings = material_of(path)
    assert (material.path, material.diffuse) == ("/MaterialX/Materials/Look", (0.0, 0.0, 1.0))
    assert material.roughness == pytest.approx(0.7)
    assert not warnings


def test_a_document_below_another_layer_and_in_variants(tmp_path):
    """looks.usda (referenced) names the documents in the variants of its variantSet `finish`: the
    scene's selection picks one."""
    mtlx_document(tmp_path / "red.mtlx", {"Look": RED})
    mtlx_document(tmp_path / "blue.mtlx", {"Look": BLUE})
    looks = new_stage(tmp_path / "looks.usda")
    prim = looks.DefinePrim("/Looks")
    finish = prim.GetVariantSets().AddVariantSet("finish")
    for variant in ("red", "blue"):
        finish.AddVariant(variant)
        finish.SetVariantSelection(variant)
        with finish.GetVariantEditContext():
            prim.GetReferences().AddReference(f"./{variant}.mtlx", "/MaterialX/Materials")
    looks.GetRootLayer().defaultPrim = "Looks"
    looks.Save()

    def author(stage, mesh):
        looks_prim = stage.DefinePrim("/World/Looks")
        looks_prim.GetReferences().AddReference("./looks.usda")
        looks_prim.GetVariantSets().AddVariantSet("finish").SetVariantSelection("blue")
    material, warnings = material_of(scene_with(tmp_path, author))
    assert material.diffuse == (0.0, 0.0, 1.0)
    assert not warnings


def test_the_material_variant_selected_is_read(tmp_path):
    def author(stage, mesh):
        material = usd_network(stage, "/World/Looks/Look", Network(STANDARD, {"metalness": 1.0}))
        surface = UsdShade.Shader(stage.GetPrimAtPath("/World/Looks/Look/Surface"))
        shade = material.GetPrim().GetVariantSets().AddVariantSet("shade")
        for variant, colour in (("dark", (0.1, 0.1, 0.1)), ("light", (0.9, 0.9, 0.9))):
            shade.AddVariant(variant)
            shade.SetVariantSelection(variant)
            with shade.GetVariantEditContext():
                surface.CreateInput("base_color", Sdf.ValueTypeNames.Color3f).Set(colour)
        shade.SetVariantSelection("dark")
    material, _ = material_of(scene_with(tmp_path, author))
    assert material.diffuse == pytest.approx((0.1, 0.1, 0.1))


def test_outputs_surface_comes_before_outputs_mtlx_surface(tmp_path):
    def author(stage, mesh):
        material = usd_network(stage, "/World/Looks/Look", BLUE)
        preview_material(stage, "/World/Looks/Preview", diffuseColor=(0.0, 1.0, 0.0))
        surface = UsdShade.Shader(stage.GetPrimAtPath("/World/Looks/Preview/Surface"))
        material.CreateSurfaceOutput().ConnectToSource(surface.ConnectableAPI(), "surface")
    material, _ = material_of(scene_with(tmp_path, author))
    assert material.diffuse == (0.0, 1.0, 0.0)


def test_outputs_mtlx_surface_is_read_where_outputs_surface_is_no_surface_drawn(tmp_path):
    def author(stage, mesh):
        material = usd_network(stage, "/World/Looks/Look", BLUE)
        other = UsdShade.Shader.Define(stage, "/World/Looks/Look/Other")
        other.CreateIdAttr("PxrSurface")
        material.CreateSurfaceOutput().ConnectToSource(other.CreateOutput("out", Sdf.ValueTypeNames.Token))
    material, warnings = material_of(scene_with(tmp_path, author))
    assert material.diffuse == (0.0, 0.0, 1.0) and not warnings


@pytest.mark.parametrize("form", ["usd", "mtlx"])
def test_a_node_the_mapping_cannot_evaluate_gives_its_default_and_a_warning(tmp_path, form):
    if form == "mtlx":
        mtlx_document(tmp_path / "looks.mtlx", {"Look": NOISY})
        path = scene_with(tmp_path, reference_document("looks.mtlx"))
    else:
        path = scene_with(tmp_path, lambda stage, mesh: usd_network(stage, "/World/Looks/Look", NOISY))
    material, warnings = material_of(path)
    assert material.diffuse == pytest.approx((0.4, 0.4, 0.4))  # base 0.5 times base_color's default 0.8
    (warning,) = warnings
    noise = "/World/Looks/Look/NodeGraphs/Look_graph/noise" if form == "mtlx" else "/World/Looks/Look/noise"
    assert (warning["prim"], warning["feature"]) == (noise, "shader")
    assert "ND_noise2d_color3 cannot be evaluated" in warning["detail"] and "inputs:base_color" in warning["detail"]


def test_coat_is_approximated_and_undrawn_inputs_named(tmp_path):
    coated = Network(STANDARD, {"base_color": (1.0, 1.0, 1.0), "coat": 0.5, "coat_color": (1.0, 0.0, 0.0),
                                "transmission": 0.5, "sheen": 0.0})
    material, warnings = material_of(scene_with(tmp_path, lambda stage, mesh: usd_network(stage, "/World/Looks/Look", coated)))
    assert material.diffuse == pytest.approx((1.0, 0.5, 0.5))  # base_color · mix(1, coat_color, coat)
    assert (material.clearcoat, material.clearcoat_roughness) == pytest.approx((0.5, 0.1))  # coat_roughness's default
    details = {w["detail"] for w in warnings if w["prim"] == "/World/Looks/Look/Surface"}
    (detail,) = details
    assert detail.startswith("inputs:coat approximated")
    assert detail.endswith("; inputs:transmission ignored")  # sheen is at its default: not named


def test_a_missing_document_is_an_asset_warning(tmp_path):
    material, warnings = material_of(scene_with(tmp_path, reference_document("absent.mtlx")))
    assert material.diffuse == (0.18, 0.18, 0.18)
    assert "asset" in {w["feature"] for w in warnings}


def test_a_document_outside_the_scene_folder_is_refused(tmp_path):
    mtlx_document(tmp_path / "looks.mtlx", {"Look": RED})
    (tmp_path / "scene").mkdir()
    path = scene_with(tmp_path / "scene", reference_document("../looks.mtlx"))
    with pytest.raises(InvalidScene, match="outside the scene folder"):
        open_scene(path, asset_root=str(tmp_path / "scene"))


def test_an_upload_with_its_document_has_every_asset(tmp_path):
    mtlx_document(tmp_path / "looks.mtlx", {"Look": RED})
    scene = open_scene(scene_with(tmp_path, reference_document("looks.mtlx")), asset_root=str(tmp_path))
    scene.require_assets()  # the reference names x.mtlx.usda, made in memory: not a missing file
    assert scene.missing_assets == []


def test_a_stage_opened_twice_reads_the_document_again_when_it_changes(tmp_path):
    mtlx_document(tmp_path / "looks.mtlx", {"Look": RED})
    path = scene_with(tmp_path, reference_document("looks.mtlx"))
    first = open_scene(path)  # holds the translation while the document changes
    mtlx_document(tmp_path / "looks.mtlx", {"Look": Network(STANDARD, {"base_color": (0.0, 0.5, 0.0)})})
    os.utime(tmp_path / "looks.mtlx", (1e9, 1e9))
    material, _ = material_of(path)
    assert material.diffuse == (0.0, 0.5, 0.0)
    assert first.evaluate().items[0].material.diffuse == (1.0, 0.0, 0.0)


def test_usd_mtlx_layout(tmp_path):
    """The translation's prims: materials, shaders (info:id the node definition) and graphs."""
    mtlx_document(tmp_path / "looks.mtlx", {"Look": NOISY})
    path = scene_with(tmp_path, lambda stage, mesh: stage.GetRootLayer().subLayerPaths.append("./looks.mtlx"))
    stage = open_scene(path)._stage
    assert UsdShade.Shader(stage.GetPrimAtPath("/MaterialX/Shaders/Look_surface")).GetShaderId() == STANDARD
    surface, _, _ = UsdShade.Material(stage.GetPrimAtPath("/MaterialX/Materials/Look")).ComputeSurfaceSource("mtlx")
    assert surface.GetPath() == Sdf.Path("/MaterialX/Materials/Look/Look_surface")
    noise = UsdShade.Shader(stage.GetPrimAtPath("/MaterialX/NodeGraphs/Look_graph/noise"))
    assert noise.GetShaderId() == "ND_noise2d_color3"


@pytest.mark.parametrize("text", [
    '<?xml version="1.0"?>\n<materialx version="1.39"><standard_surface name="a" type="surfaceshader"><input name=',
    "not xml at all",
], ids=["truncated", "not xml"])
def test_an_unreadable_document_is_an_asset_warning_and_the_stage_still_opens(tmp_path, text):
    (tmp_path / "looks.mtlx").write_text(text)
    material, warnings = material_of(scene_with(tmp_path, reference_document("looks.mtlx")))
    assert material.diffuse == (0.18, 0.18, 0.18)
    unreadable = [w for w in warnings if w["feature"] == "asset" and w["prim"] == "/"]
    assert unreadable and "looks.mtlx is unreadable" in unreadable[0]["detail"]


def test_a_document_including_one_outside_the_scene_folder_is_refused(tmp_path):
    mtlx_document(tmp_path / "outside.mtlx", {"Other": BLUE})
    (tmp_path / "scene").mkdir()
    (tmp_path / "scene" / "looks.mtlx").write_text(
        '<?xml version="1.0"?>\n<materialx version="1.39" xmlns:xi="http://www.w3.org/2001/XInclude">\n'
        '  <xi:include href="../outside.mtlx" />\n</materialx>\n')
    path = scene_with(tmp_path / "scene", reference_document("looks.mtlx"))
    with pytest.raises(InvalidScene, match="outside.mtlx is outside the scene folder"):
        open_scene(path, asset_root=str(tmp_path / "scene"))
    assert open_scene(path, asset_root=str(tmp_path)).info()["warnings"] == []  # inside a wider folder it reads
