"""The stage: metadata, time, transforms, visibility, purpose, instancing, up axis, caching,
bad files, confinement and limits."""

import math
import os

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from renderer.errors import BadOption, InvalidScene, NotFound, TooLarge
from renderer.scene import StageScene, open_scene


def write(tmp_path, body: str, name: str = "scene.usda", metadata: str = "") -> str:
    path = tmp_path / name
    path.write_text(f"#usda 1.0\n(\n{metadata}\n)\n{body}")
    return str(path)


def origin(item) -> np.ndarray:
    return item.world[:3, 3]


def items_by_path(frame) -> dict:
    return {item.path: item for item in frame.items}


MOVING_SPHERE = """
def Sphere "Ball"
{
    double3 xformOp:translate.timeSamples = {10: (0, 0, 0), 50: (8, 0, 0)}
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""


# -- metadata and time ----------------------------------------------------------------------------


def test_stage_metadata(tmp_path):
    path = write(tmp_path, MOVING_SPHERE, metadata='upAxis = "Z"\nmetersPerUnit = 1\ntimeCodesPerSecond = 30\nstartTimeCode = 10\nendTimeCode = 50')
    scene = open_scene(path)
    assert isinstance(scene, StageScene) and scene.path == path
    assert scene.time_range == (10, 50) and scene.fps == 30
    assert scene.up_axis == "Z" and scene.meters_per_unit == 1
    info = scene.info()
    assert info["time_range"] == [10, 50] and info["fps"] == 30 and info["up_axis"] == "Z"
    assert info["meters_per_unit"] == 1


def test_unauthored_metadata_defaults(tmp_path):
    scene = open_scene(write(tmp_path, 'def Sphere "S"\n{\n}\n'))
    assert scene.time_range == (0, 0) and scene.fps == 24 and scene.up_axis == "Y"
    assert scene.meters_per_unit == pytest.approx(0.01)
    frame = scene.evaluate(None)
    assert frame.time == 0 and not frame.time_held


def test_time_samples_interpolate_and_hold_outside_the_range(tmp_path):
    scene = open_scene(write(tmp_path, MOVING_SPHERE, metadata="startTimeCode = 10\nendTimeCode = 50"))
    default = scene.evaluate(None)
    assert default.time == 10 and np.allclose(origin(default.items[0]), 0)
    assert np.allclose(origin(scene.evaluate(20).items[0]), (2, 0, 0))
    assert np.allclose(origin(scene.evaluate(45).items[0]), (7, 0, 0))
    inside, after, before = scene.evaluate(50), scene.evaluate(80), scene.evaluate(-5)
    assert not inside.time_held and after.time_held and before.time_held
    assert np.allclose(origin(after.items[0]), (8, 0, 0)) and np.allclose(origin(before.items[0]), 0)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_time_is_a_bad_option(tmp_path, bad):
    scene = open_scene(write(tmp_path, MOVING_SPHERE))
    with pytest.raises(BadOption, match="time must be finite"):
        scene.evaluate(bad)


def test_xform_op_order_is_applied(tmp_path):
    # p_world = T · Rz(90°) · S · p: the local point (1, 0, 0) lands at (1, 2, 0) + Rz(90)(2, 0, 0)
    path = write(tmp_path, """
def Xform "Parent"
{
    double3 xformOp:translate = (1, 2, 0)
    float xformOp:rotateZ.timeSamples = {0: 0, 10: 90}
    float3 xformOp:scale = (2, 2, 2)
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateZ", "xformOp:scale"]
    def Cube "Box"
    {
        double size = 1
    }
}
""")
    scene = open_scene(path)
    for time, expected in ((0, (3, 2, 0)), (10, (1, 4, 0)), (5, (1 + 2 * math.cos(math.pi / 4), 2 + 2 * math.sin(math.pi / 4), 0))):
        world = scene.evaluate(time).items[0].world
        assert np.allclose(world @ [1, 0, 0, 1], [*expected, 1], atol=1e-5), time


# -- what is drawn ---------------------------------------------------------------------------------


def test_visibility_is_inherited_and_time_sampled(tmp_path):
    path = write(tmp_path, """
def Xform "Hidden"
{
    token visibility = "invisible"
    def Sphere "Child"
    {
    }
}
def Sphere "Blinking"
{
    token visibility.timeSamples = {0: "inherited", 5: "invisible"}
}
""")
    scene = open_scene(path)
    assert [i.path for i in scene.evaluate(0).items] == ["/Blinking"]
    assert scene.evaluate(7).items == []


def test_purpose_render_and_default_are_drawn_proxy_and_guide_are_not(tmp_path):
    path = write(tmp_path, """
def Sphere "Default"
{
}
def Sphere "Render"
{
    uniform token purpose = "render"
}
def Sphere "Proxy"
{
    uniform token purpose = "proxy"
}
def Xform "Guides"
{
    uniform token purpose = "guide"
    def Sphere "Inherits"
    {
    }
}
""")
    assert [i.path for i in open_scene(path).evaluate(0).items] == ["/Default", "/Render"]


def test_double_sided_and_reflection_amount_reach_the_draw_item(tmp_path):
    # a Plane is double-sided unless told otherwise (its schema's fallback); other gprims are not
    path = write(tmp_path, 'def Cube "Two"\n{\nuniform bool doubleSided = 1\nfloat reflection:amount = 0.25\n}\n'
                 'def Cube "One"\n{\n}\ndef Plane "Card"\n{\n}\n')
    items = items_by_path(open_scene(path).evaluate(0))
    assert items["/Two"].double_sided and items["/Two"].reflection_amount == 0.25 and items["/Two"].reflective
    assert not items["/One"].double_sided and items["/One"].reflection_amount is None and not items["/One"].reflective
    assert items["/Card"].double_sided


def test_instanceable_prims_share_their_prototype_geometry(tmp_path):
    path = write(tmp_path, """
class Xform "Tree"
{
    def Mesh "Leaf"
    {
        int[] faceVertexCounts = [3]
        int[] faceVertexIndices = [0, 1, 2]
        point3f[] points = [(0,0,0), (1,0,0), (0,1,0)]
    }
}
def Xform "A" (
    instanceable = true
    references = </Tree>
)
{
    double3 xformOp:translate = (5, 0, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
def Xform "B" (
    instanceable = true
    references = </Tree>
)
{
    double3 xformOp:translate = (0, 7, 0)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
""")
    frame = open_scene(path).evaluate(0)
    items = items_by_path(frame)
    assert sorted(items) == ["/A/Leaf", "/B/Leaf"]
    assert items["/A/Leaf"].geometry_key == items["/B/Leaf"].geometry_key
    assert len(frame.geometries) == 1 and frame.triangle_count == 2
    assert np.allclose(origin(items["/A/Leaf"]), (5, 0, 0)) and np.allclose(origin(items["/B/Leaf"]), (0, 7, 0))


POINT_INSTANCER = """
def PointInstancer "Crowd"
{
    double3 xformOp:translate = (0, 0, 10)
    uniform token[] xformOpOrder = ["xformOp:translate"]
    rel prototypes = [</Crowd/Protos/Ball>, </Crowd/Protos/Box>]
    int[] protoIndices = [0, 1, 0, 1]
    point3f[] positions.timeSamples = {
        0: [(0,0,0), (1,0,0), (2,0,0), (3,0,0)],
        10: [(0,10,0), (1,10,0), (2,10,0), (3,10,0)],
    }
    quath[] orientations = [(1,0,0,0), (0.70710678,0,0,0.70710678), (1,0,0,0), (1,0,0,0)]
    float3[] scales = [(1,1,1), (1,1,1), (2,2,2), (1,1,1)]
    int64[] invisibleIds = [3]
    def Scope "Protos"
    {
        def Sphere "Ball"
        {
            double radius = 0.5
        }
        def Xform "Box"
        {
            double3 xformOp:translate = (0, 0, 1)
            uniform token[] xformOpOrder = ["xformOp:translate"]
            def Cube "Cube"
            {
                double size = 0.5
            }
        }
    }
}
"""


def test_point_instancer_positions_at_the_time(tmp_path):
    scene = open_scene(write(tmp_path, POINT_INSTANCER))
    frame = scene.evaluate(5)
    items = items_by_path(frame)
    # instance 3 is invisible; the prototypes are drawn only through the instancer
    assert list(items) == ["/Crowd[0]/Crowd/Protos/Ball", "/Crowd[1]/Crowd/Protos/Box/Cube", "/Crowd[2]/Crowd/Protos/Ball"]
    assert np.allclose(origin(items["/Crowd[0]/Crowd/Protos/Ball"]), (0, 5, 10))
    # instance 1: rotated 90° about Z, its prototype root moved 1 along Z first
    box = items["/Crowd[1]/Crowd/Protos/Box/Cube"]
    assert np.allclose(origin(box), (1, 5, 11), atol=1e-5)
    assert np.allclose(box.world[:3, :3] @ [1, 0, 0], (0, 1, 0), atol=1e-3)  # quath: half precision
    ball2 = items["/Crowd[2]/Crowd/Protos/Ball"]
    assert np.allclose(ball2.world_bounds_max - ball2.world_bounds_min, 2, atol=1e-5)  # scale 2, radius 0.5
    assert items["/Crowd[0]/Crowd/Protos/Ball"].geometry_key == ball2.geometry_key == "/Crowd/Protos/Ball"
    assert np.allclose(origin(items_by_path(scene.evaluate(10))["/Crowd[2]/Crowd/Protos/Ball"]), (2, 10, 10))


def test_point_instancer_with_bad_proto_index_is_skipped_with_a_problem(tmp_path):
    body = POINT_INSTANCER.replace("int[] protoIndices = [0, 1, 0, 1]", "int[] protoIndices = [0, 1, 5, 1]")
    body += 'def Sphere "Fine"\n{\n}\n'
    scene = open_scene(write(tmp_path, body))
    assert [item.path for item in scene.evaluate(0).items] == ["/Fine"]
    assert "/Crowd: instancing: protoIndex 5 names none of its 2 prototypes; instances skipped" in [w.line for w in scene.warnings]


def test_point_instancer_with_missing_prototype_draws_the_others(tmp_path):
    body = POINT_INSTANCER.replace("rel prototypes = [</Crowd/Protos/Ball>, </Crowd/Protos/Box>]",
                                   "rel prototypes = [</Crowd/Protos/Ball>, </Crowd/Protos/Gone>]")
    scene = open_scene(write(tmp_path, body))
    assert [item.path for item in scene.evaluate(0).items] == ["/Crowd[0]/Crowd/Protos/Ball", "/Crowd[2]/Crowd/Protos/Ball"]
    assert "/Crowd: instancing: prototype /Crowd/Protos/Gone does not exist; its instances are skipped" in [w.line for w in scene.warnings]


# -- up axis ---------------------------------------------------------------------------------------


def test_z_up_stage_is_rotated_into_y_up(tmp_path):
    path = write(tmp_path, """
def Sphere "Ball"
{
    double3 xformOp:translate = (1, 2, 3)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
def Camera "Cam"
{
    double3 xformOp:translate = (0, -10, 0)
    float xformOp:rotateX = 90
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateX"]
}
def DistantLight "Down"
{
}
def Xform "Probe"
{
    double3 xformOp:translate = (4, 5, 6)
    uniform token[] xformOpOrder = ["xformOp:translate"]
    uniform float3 probe:boxMin = (-1, -2, -3)
    uniform float3 probe:boxMax = (1, 2, 3)
}
""", metadata='upAxis = "Z"')
    scene = open_scene(path)
    frame = scene.evaluate(0)
    assert np.allclose(frame.stage_to_world @ [1, 2, 3, 1], [1, 3, -2, 1])
    assert np.allclose(origin(frame.items[0]), (1, 3, -2))
    assert np.allclose(frame.bounds_min, (0, 2, -3)) and np.allclose(frame.bounds_max, (2, 4, -1))
    # the Z-up camera looking along stage +Y looks along render -Z, its up (stage +Z) is render +Y
    camera = frame.cameras["/Cam"].world
    assert np.allclose(camera[:3, :3] @ [0, 0, -1], (0, 0, -1), atol=1e-6)
    assert np.allclose(camera[:3, :3] @ [0, 1, 0], (0, 1, 0), atol=1e-6)
    assert np.allclose(camera[:3, 3], (0, 0, 10))
    # the light's -Z is stage down, render -Y
    assert np.allclose(frame.lights[0].direction, (0, -1, 0), atol=1e-6)
    probe = frame.probes[0]
    assert np.allclose(probe.position, (4, 6, -5))
    assert np.allclose(probe.world @ [1, 2, 3, 1], [5, 9, -7, 1])  # local box corner -> render world
    listed = scene.info()["probes"][0]  # info speaks stage coordinates
    assert listed["position"] == [4, 5, 6] and listed["box_min"] == [3, 3, 3] and listed["box_max"] == [5, 7, 9]


# -- caching ---------------------------------------------------------------------------------------


def test_static_geometry_is_one_object_animated_points_get_new_versions(tmp_path):
    path = write(tmp_path, MOVING_SPHERE + """
def Mesh "Wave"
{
    int[] faceVertexCounts = [3]
    int[] faceVertexIndices = [0, 1, 2]
    point3f[] points.timeSamples = {0: [(0,0,0), (1,0,0), (0,1,0)], 10: [(0,0,0), (1,0,0), (0,3,0)]}
}
""")
    scene = open_scene(path)
    a, b, c = scene.evaluate(0), scene.evaluate(5), scene.evaluate(5)
    assert a.geometries["/Ball"] is b.geometries["/Ball"] and a.geometries["/Ball"].version == b.geometries["/Ball"].version
    wave_a, wave_b = a.geometries["/Wave"], b.geometries["/Wave"]
    assert wave_b.version != wave_a.version and wave_b is not wave_a
    assert wave_a.positions[2, 1] == pytest.approx(1) and wave_b.positions[2, 1] == pytest.approx(2)
    assert c.geometries["/Wave"] is wave_b  # the same time again: nothing to re-upload


# -- bad input -------------------------------------------------------------------------------------


def test_missing_file_is_not_found(tmp_path):
    with pytest.raises(NotFound, match="not found"):
        open_scene(str(tmp_path / "nope.usda"))


@pytest.mark.parametrize(
    "name, content, diagnostic",
    [
        ("text.usda", b"hello world\n", "is not a valid usda layer"),
        ("cut.usda", b'#usda 1.0\ndef Xform "A"\n{\n    double3 xformOp:translate = (1,', "parse error"),
        ("plain.txt", b"x", "Cannot determine file format"),
    ],
)
def test_unreadable_files_are_invalid_scenes_with_usd_diagnostics(tmp_path, name, content, diagnostic):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(InvalidScene) as caught:
        open_scene(str(path))
    assert any(diagnostic in line for line in caught.value.problems), caught.value.problems
    assert "\n" not in caught.value.message and "pxrInternal" not in caught.value.message


def test_truncated_usdc_is_an_invalid_scene(tmp_path):
    stage = Usd.Stage.CreateNew(str(tmp_path / "full.usdc"))
    UsdGeom.Sphere.Define(stage, "/S")
    stage.Save()
    data = (tmp_path / "full.usdc").read_bytes()
    (tmp_path / "cut.usdc").write_bytes(data[: len(data) // 2])
    with pytest.raises(InvalidScene) as caught:
        open_scene(str(tmp_path / "cut.usdc"))
    assert any("corrupt" in line or "truncated" in line for line in caught.value.problems), caught.value.problems


def test_composition_cycles_are_problems_not_hangs(tmp_path):
    own = write(tmp_path, 'def Sphere "S"\n{\n}\n', name="self.usda", metadata="subLayers = [@./self.usda@]")
    scene = open_scene(own)
    assert len(scene.evaluate(0).items) == 1
    assert any("cycles" in line for line in scene.problems), scene.problems
    write(tmp_path, 'def Xform "B" (references = @./a.usda@</A>)\n{\n}\n', name="b.usda")
    scene = open_scene(write(tmp_path, 'def Xform "A" (references = @./b.usda@</B>)\n{\n}\n', name="a.usda"))
    assert any("Cycle detected" in line for line in scene.problems), scene.problems
    assert all("0x" not in line for line in scene.problems)  # no run-dependent addresses


def test_missing_reference_is_a_problem(tmp_path):
    scene = open_scene(write(tmp_path, 'def Xform "A" (references = @./gone.usda@</B>)\n{\n}\n'))
    assert any("gone.usda" in line for line in scene.problems), scene.problems
    [warning] = scene.warnings
    assert (warning.prim, warning.feature) == ("/A", "asset") and "gone.usda" in warning.detail


def test_triangle_limit(tmp_path):
    path = write(tmp_path, 'def Cube "A"\n{\n}\ndef Cube "B"\n{\n}\n')
    assert open_scene(path, max_triangles=24).info()["triangles"] == 24
    with pytest.raises(TooLarge, match="over 23 triangles"):
        open_scene(path, max_triangles=23)


def test_single_mesh_over_the_limit_is_refused_before_it_is_built(tmp_path):
    path = write(tmp_path, 'def Mesh "M"\n{\nint[] faceVertexCounts = [5]\nint[] faceVertexIndices = [0,1,2,3,4]\n'
                 "point3f[] points = [(0,0,0),(1,0,0),(1,1,0),(0,1,0),(0,2,0)]\n}\n")
    with pytest.raises(TooLarge, match="mesh /M has 3 triangles, over the limit of 2"):
        open_scene(path, max_triangles=2)


# -- confinement -----------------------------------------------------------------------------------


@pytest.fixture
def outside(tmp_path):
    """A scene folder `scene/` and, beside it, a layer it must not reach."""
    (tmp_path / "scene").mkdir()
    write(tmp_path, 'def Sphere "Secret"\n{\n}\n', name="secret.usda")
    return tmp_path


@pytest.mark.parametrize(
    "arc",
    [
        ("", "subLayers = [@../secret.usda@]"),
        ('def "R" (references = @../secret.usda@</Secret>)\n{\n}\n', ""),
        ('def "P" (payload = @../secret.usda@</Secret>)\n{\n}\n', ""),
    ],
    ids=["sublayer", "reference", "payload"],
)
def test_layers_outside_the_asset_root_are_refused(outside, arc):
    body, metadata = arc
    path = write(outside / "scene", body, metadata=metadata)
    assert open_scene(path).evaluate(0).items  # without a root it composes
    with pytest.raises(InvalidScene, match=r"layer .*secret\.usda is outside the scene folder"):
        open_scene(path, asset_root=str(outside / "scene"))


def test_symlink_out_of_the_asset_root_is_refused(outside):
    os.symlink(outside / "secret.usda", outside / "scene" / "inside.usda")
    path = write(outside / "scene", 'def "R" (references = @./inside.usda@</Secret>)\n{\n}\n')
    with pytest.raises(InvalidScene, match="outside the scene folder"):
        open_scene(path, asset_root=str(outside / "scene"))


def test_asset_paths_outside_the_root_are_refused_even_if_missing(outside):
    path = write(outside / "scene", 'def Shader "T"\n{\nuniform token info:id = "UsdUVTexture"\nasset inputs:file = @../../etc/tex.png@\n}\n')
    with pytest.raises(InvalidScene, match=r"asset /T.inputs:file .*tex\.png is outside the scene folder"):
        open_scene(path, asset_root=str(outside / "scene"))


def test_scene_inside_its_root_opens(outside):
    write(outside / "scene", 'def Sphere "Part"\n{\n}\n', name="part.usda")
    path = write(outside / "scene", 'def "R" (references = @./part.usda@</Part>)\n{\n}\n')
    assert len(open_scene(path, asset_root=str(outside / "scene")).evaluate(0).items) == 1
    with pytest.raises(InvalidScene, match="scene file .* is outside"):
        open_scene(str(outside / "secret.usda"), asset_root=str(outside / "scene"))


def test_value_clips_outside_the_asset_root_are_refused(outside):
    # the stage lists clip layers among its used layers
    write(outside, 'over "Ball"\n{\n    double radius.timeSamples = {0: 3}\n}\n', name="clip.usda")
    path = write(outside / "scene", """
def Sphere "Ball" (
    clips = {
        dictionary default = {
            asset[] assetPaths = [@../clip.usda@]
            double2[] active = [(0, 0)]
            string primPath = "/Ball"
            double2[] times = [(0, 0)]
        }
    }
)
{
}
""")
    with pytest.raises(InvalidScene, match=r"clip\.usda is outside the scene folder"):
        open_scene(path, asset_root=str(outside / "scene"))
    assert open_scene(path).evaluate(0).geometries["/Ball"].bounds_max[0] == pytest.approx(3)  # the clip applies


def test_asset_arrays_are_anchored_to_their_layer(outside):
    path = write(outside / "scene", 'def Xform "X"\n{\n    asset[] custom:files = [@./ok.png@, @../../etc/away.png@]\n}\n')
    with pytest.raises(InvalidScene, match=r"asset /X.custom:files .*/etc/away\.png is outside"):
        open_scene(path, asset_root=str(outside / "scene"))
    path = write(outside / "scene", 'def Xform "X"\n{\n    asset[] custom:files = [@./ok.png@]\n}\n')
    scene = open_scene(path, asset_root=str(outside / "scene"))
    assert scene.problems == [] and scene.warnings == []


@pytest.mark.parametrize("clipped", ["/Root", "/Root/Mesh"])
def test_points_animated_only_by_value_clips_move(tmp_path, clipped):
    """A mesh whose points come only from value clips (authored on the mesh or on an ancestor)
    is animated: its bounds follow the clip's samples."""
    samples = "{0: [(0, 0, 0), (1, 0, 0), (0, 1, 0)], 1: [(0, 0, 0), (2, 0, 0), (0, 2, 0)]}"
    write(tmp_path, f'over "Root"\n{{\n    over "Mesh"\n    {{\n        point3f[] points.timeSamples = {samples}\n    }}\n}}\n',
          name="clip.usda")
    write(tmp_path, 'over "Root"\n{\n    over "Mesh"\n    {\n        point3f[] points\n    }\n}\n', name="manifest.usda")
    clips = f"""(
    clips = {{
        dictionary default = {{
            asset[] assetPaths = [@./clip.usda@]
            asset manifestAssetPath = @./manifest.usda@
            string primPath = "{clipped}"
            double2[] active = [(0, 0)]
            double2[] times = [(0, 0), (1, 1)]
        }}
    }}
)"""
    on_root, on_mesh = (clips, "") if clipped == "/Root" else ("", clips)
    path = write(tmp_path, f"""
def Xform "Root" {on_root}
{{
    def Mesh "Mesh" {on_mesh}
    {{
        int[] faceVertexCounts = [3]
        int[] faceVertexIndices = [0, 1, 2]
    }}
}}
""", metadata="startTimeCode = 0\nendTimeCode = 1")
    scene = open_scene(path)
    assert [scene.evaluate(t).geometries["/Root/Mesh"].bounds_max[0] for t in (0.0, 0.5, 1.0)] == pytest.approx([1.0, 1.5, 2.0])
