"""Reflection probes: authored attributes with their defaults, transforms, automatic probes, info."""

import numpy as np
import pytest

from renderer.scene import open_scene


def write(tmp_path, body: str, name: str = "scene.usda") -> str:
    path = tmp_path / name
    path.write_text("#usda 1.0\n" + body)
    return str(path)


CHROME = """
def Material "Chrome"
{
    token outputs:surface.connect = </Chrome/Surface.outputs:surface>
    def Shader "Surface"
    {
        uniform token info:id = "UsdPreviewSurface"
        float inputs:metallic = 1
        token outputs:surface
    }
}
"""


def mirror_ball(name: str, translate: str) -> str:
    return f"""
def Sphere "{name}" (
    prepend apiSchemas = ["MaterialBindingAPI"]
)
{{
    rel material:binding = </Chrome>
    double radius = 0.25
    double3 xformOp:translate = {translate}
    uniform token[] xformOpOrder = ["xformOp:translate"]
}}
"""


def probes_by_path(frame) -> dict:
    return {probe.path: probe for probe in frame.probes}


def test_probe_defaults(tmp_path):
    path = write(tmp_path, 'def Xform "Probe"\n{\nuniform int probe:resolution = 128\n}\n')
    probe = open_scene(path).evaluate(0).probes[0]
    assert probe.path == "/Probe" and probe.resolution == 128 and not probe.automatic
    assert probe.box_min is None and probe.box_max is None and not probe.bounded
    assert probe.influence_min is None and probe.influence_max is None
    assert (probe.blend_distance, probe.priority, probe.near, probe.far) == (0.5, 0, 0.05, 1000)
    assert (probe.update, probe.interval, probe.owner, probe.applies_to) == ("everyFrame", 1, None, None)


def test_authored_probe_attributes(tmp_path):
    path = write(tmp_path, """
def Xform "Room"
{
    double3 xformOp:translate = (1, 2, 3)
    uniform token[] xformOpOrder = ["xformOp:translate"]
    uniform float3 probe:boxMin = (-4, -1, -4)
    uniform float3 probe:boxMax = (4, 3, 4)
    uniform float3 probe:influenceMin = (-3, -1, -3)
    uniform float3 probe:influenceMax = (3, 2, 3)
    uniform float probe:blendDistance = 0.25
    uniform int probe:priority = 2
    uniform int probe:resolution = 64
    uniform float probe:near = 0.1
    uniform float probe:far = 50
    uniform token probe:update = "everyNFrames"
    uniform int probe:interval = 4
    rel probe:owner = </Room/Mirror>
    def Cube "Mirror"
    {
    }
}
""")
    probe = open_scene(path).evaluate(0).probes[0]
    assert probe.position.tolist() == [1, 2, 3]
    assert probe.box_min.tolist() == [-4, -1, -4] and probe.box_max.tolist() == [4, 3, 4]
    assert probe.influence_min.tolist() == [-3, -1, -3] and probe.influence_max.tolist() == [3, 2, 3]
    assert (probe.blend_distance, probe.priority, probe.resolution) == (0.25, 2, 64)
    assert probe.near == pytest.approx(0.1) and probe.far == 50
    assert (probe.update, probe.interval, probe.owner) == ("everyNFrames", 4, "/Room/Mirror")


def test_influence_defaults_to_the_proxy_box_and_rotated_probe_world(tmp_path):
    path = write(tmp_path, """
def Xform "Hall"
{
    double3 xformOp:translate = (10, 0, 0)
    float xformOp:rotateY = 90
    uniform token[] xformOpOrder = ["xformOp:translate", "xformOp:rotateY"]
    uniform float3 probe:boxMin = (-4, -1, -1)
    uniform float3 probe:boxMax = (4, 1, 1)
}
""")
    scene = open_scene(path)
    probe = scene.evaluate(0).probes[0]
    assert probe.influence_min.tolist() == [-4, -1, -1] and probe.influence_max.tolist() == [4, 1, 1]
    assert probe.position == pytest.approx((10, 0, 0))
    assert np.allclose(probe.world @ [4, 0, 0, 1], [10, 0, -4, 1], atol=1e-5)  # local +X -> world -Z
    listed = scene.info()["probes"][0]
    assert listed == {"path": "/Hall", "position": [10, 0, 0], "box_min": [9, -1, -4], "box_max": [11, 1, 4],
                      "resolution": 256, "automatic": False}


@pytest.mark.parametrize(
    "attributes, problem",
    [
        ("uniform int probe:resolution = 0", "probe:resolution = 0 is invalid; default 256 used"),
        ("uniform float probe:blendDistance = -1", "probe:blendDistance = -1 is invalid; default 0.5 used"),
        ('uniform token probe:update = "sometimes"', "probe:update 'sometimes' is not one of everyFrame, once, everyNFrames, timeSliced; everyFrame used"),
        ("uniform float3 probe:boxMin = (1, 1, 1)", "probe:boxMin and probe:boxMax must both be authored; box ignored"),
        ("uniform float3 probe:boxMin = (1, 1, 1)\nuniform float3 probe:boxMax = (0, 2, 2)", "is not a box; ignored"),
        ("uniform float probe:far = 0.01", "probe:far = 0.01 is invalid; default 1000.0 used"),
    ],
)
def test_bad_probe_values_fall_back_to_defaults_with_a_problem(tmp_path, attributes, problem):
    scene = open_scene(write(tmp_path, f'def Xform "P"\n{{\n{attributes}\n}}\n'))
    probe = scene.evaluate(0).probes[0]
    assert (probe.resolution, probe.blend_distance, probe.update, probe.box_min, probe.far) == (256, 0.5, "everyFrame", None, 1000)
    assert any(w.prim == "/P" and w.feature == "probe" and problem in w.detail for w in scene.warnings), scene.warnings


BOUNDED_PROBE = """
def Xform "Probe"
{
    float xformOp:rotateY = 90
    uniform token[] xformOpOrder = ["xformOp:rotateY"]
    uniform float3 probe:boxMin = (-4, -1, -1)
    uniform float3 probe:boxMax = (4, 1, 1)
}
"""


def test_automatic_probes_for_reflective_gprims_outside_bounded_influences(tmp_path):
    # the probe box, rotated, covers world x in [-1, 1], z in [-4, 4]: (0, 0, 3) is inside,
    # (3, 0, 0) is not, though it lies inside the box's unrotated extent
    body = CHROME + BOUNDED_PROBE + mirror_ball("Covered", "(0, 0, 3)") + mirror_ball("Alone", "(3, 0, 0)")
    body += 'def Sphere "Matte"\n{\n    double3 xformOp:translate = (20, 0, 0)\n    uniform token[] xformOpOrder = ["xformOp:translate"]\n}\n'
    scene = open_scene(write(tmp_path, body))
    probes = probes_by_path(scene.evaluate(0))
    assert list(probes) == ["/Probe", "/Alone"]
    automatic = probes["/Alone"]
    assert automatic.automatic and automatic.applies_to == "/Alone" and automatic.owner == "/Alone"
    assert automatic.position == pytest.approx((3, 0, 0), abs=1e-6) and automatic.box_min is None
    assert np.allclose(automatic.world[:3, 3], (3, 0, 0), atol=1e-6)
    info = scene.info()
    assert info["reflective"] == ["/Covered", "/Alone"]
    assert info["probes"][1] == {"path": "/Alone", "position": [3, 0, 0], "box_min": None, "box_max": None,
                                 "resolution": 256, "automatic": True}


def test_unbounded_probe_does_not_cover_anything(tmp_path):
    body = CHROME + 'def Xform "Everywhere"\n{\nuniform int probe:priority = 1\n}\n' + mirror_ball("Ball", "(0, 0, 0)")
    assert [p.path for p in open_scene(write(tmp_path, body)).evaluate(0).probes] == ["/Everywhere", "/Ball"]


def test_reflection_amount_makes_a_gprim_reflective(tmp_path):
    body = 'def Cube "Glossy"\n{\nfloat reflection:amount = 0.5\n}\ndef Cube "Dull"\n{\nfloat reflection:amount = 0\n}\n'
    assert [p.path for p in open_scene(write(tmp_path, body)).evaluate(0).probes] == ["/Glossy"]


def test_automatic_probe_follows_its_gprim_and_the_box_at_the_time(tmp_path):
    body = CHROME + BOUNDED_PROBE + """
def Sphere "Orbit" (
    prepend apiSchemas = ["MaterialBindingAPI"]
)
{
    rel material:binding = </Chrome>
    double3 xformOp:translate.timeSamples = {0: (0, 0, 0), 10: (10, 0, 0)}
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
"""
    scene = open_scene(write(tmp_path, body))
    assert [p.path for p in scene.evaluate(0).probes] == ["/Probe"]  # inside the box at the start
    later = probes_by_path(scene.evaluate(5))
    assert later["/Orbit"].position == pytest.approx((5, 0, 0), abs=1e-5)
