"""Bakes over HTTP: the faces pass the marker check of SPEC §4, every file is downloadable, and the
listing, deletion and zip behave."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pytest

from .support import FACE_NAMES, decode, face_texel, marker_table, open_stage

FACE_SIZE = 64


@pytest.fixture(scope="module")
def marker_bake(api):
    answer = api.post("/v1/bakes", json={"scene": "cubemap_markers", "probe": "/World/MarkerProbe",
                                         "size": FACE_SIZE, "layout": "cross", "format": "exr"})
    assert answer.status_code == 201, answer.text
    return answer


def test_bake_answers_201_with_manifest_id_and_urls(marker_bake):
    manifest = marker_bake.json()
    assert len(manifest["id"]) == 32 and int(manifest["id"], 16) >= 0
    assert marker_bake.headers["location"] == f"/v1/bakes/{manifest['id']}/manifest.json"
    assert manifest["face_size"] == FACE_SIZE and manifest["layout"] == "cross"
    assert manifest["face_order"] == list(FACE_NAMES)
    for face in FACE_NAMES:
        assert f"{face}.exr" in manifest["files"]
        assert manifest["urls"]["faces"][face] == f"/v1/bakes/{manifest['id']}/faces/{face}.exr"
    assert "cross.exr" in manifest["files"]
    assert set(manifest["urls"]["files"]) == set(manifest["files"])


def test_faces_are_half_rgba_and_show_each_marker_where_the_convention_puts_it(api, marker_bake):
    bake_id = marker_bake.json()["id"]
    faces = {}
    for face in FACE_NAMES:
        answer = api.get(f"/v1/bakes/{bake_id}/faces/{face}.exr")
        assert answer.status_code == 200 and answer.headers["content-type"] == "image/x-exr"
        image = decode(answer.content, ".exr")
        assert image.size == (FACE_SIZE, FACE_SIZE)
        assert image.format == "half" and image.channels == ["R", "G", "B", "A"]
        faces[face] = image.pixels
    markers = marker_table(open_stage("cubemap_markers"))
    assert len(markers) >= 10
    for name, marker in markers.items():
        face, column, row = face_texel(marker["direction"], FACE_SIZE)
        assert face == marker["face"], name
        texel = faces[face][row, column]
        emission = np.array(marker["emissiveColor"], np.float32)
        assert np.allclose(texel[:3], emission, atol=0.1 * emission.max()), f"{name}: {face}[{row}, {column}] = {texel}"
        assert texel[3] == pytest.approx(1.0, abs=0.01), name
    # the black sky shows where no marker is: the texel mirrored left–right on pz is empty
    face, column, row = face_texel(markers["off_axis_pz"]["direction"], FACE_SIZE)
    assert faces[face][row, FACE_SIZE - 1 - column, :3].max() < 0.05


def test_every_listed_file_downloads_and_the_cross_is_4n_by_3n(api, marker_bake):
    manifest = marker_bake.json()
    for name, url in manifest["urls"]["files"].items():
        answer = api.get(url)
        assert answer.status_code == 200, name
    cross = decode(api.get(manifest["urls"]["files"]["cross.exr"]).content, ".exr")
    assert cross.size == (4 * FACE_SIZE, 3 * FACE_SIZE)
    assert cross.pixels[:FACE_SIZE, :FACE_SIZE, 3].max() == 0  # unused cell, transparent
    served = api.get(manifest["urls"]["manifest"])
    assert served.status_code == 200 and served.json()["id"] == manifest["id"]


def test_zip_holds_the_manifest_and_every_file(api, marker_bake):
    manifest = marker_bake.json()
    answer = api.get(manifest["urls"]["zip"])
    assert answer.status_code == 200 and answer.headers["content-type"] == "application/zip"
    archive = zipfile.ZipFile(io.BytesIO(answer.content))
    assert archive.testzip() is None
    assert set(archive.namelist()) == set(manifest["files"])
    assert json.loads(archive.read("manifest.json"))["id"] == manifest["id"]
    assert archive.read("px.exr") == api.get(manifest["urls"]["faces"]["px"]).content


def test_position_bake_with_png_faces_and_latlong(api):
    png = api.post("/v1/bakes", json={"scene": "cubemap_markers", "position": [0, 1, 0], "size": 16, "format": "png"})
    assert png.status_code == 201, png.text
    manifest = png.json()
    assert {f"{face}.png" for face in FACE_NAMES} <= set(manifest["files"])
    face = decode(api.get(manifest["urls"]["files"]["pz.png"]).content, ".png")
    assert face.size == (16, 16) and face.format == "uint8"
    latlong = api.post("/v1/bakes", json={"scene": "cubemap_markers", "position": [0, 1, 0], "size": 16, "layout": "latlong"})
    assert latlong.status_code == 201, latlong.text
    image = decode(api.get(latlong.json()["urls"]["files"]["latlong.exr"]).content, ".exr")
    assert image.size == (64, 32)


def test_list_and_delete(api):
    created = api.post("/v1/bakes", json={"scene": "cubemap_markers", "position": [0, 1, 0], "size": 8})
    assert created.status_code == 201, created.text
    bake_id = created.json()["id"]
    listing = api.get("/v1/bakes").json()["bakes"]
    assert listing[0]["id"] == bake_id  # newest first
    assert listing[0]["scene"] == "cubemap_markers" and listing[0]["face_size"] == 8
    assert api.delete(f"/v1/bakes/{bake_id}").status_code == 204
    assert bake_id not in {entry["id"] for entry in api.get("/v1/bakes").json()["bakes"]}
    for path in (f"/v1/bakes/{bake_id}/manifest.json", f"/v1/bakes/{bake_id}/faces/px.exr", f"/v1/bakes/{bake_id}.zip"):
        gone = api.get(path)
        assert gone.status_code == 404 and gone.json()["error"] == "not_found", path
    assert api.delete(f"/v1/bakes/{bake_id}").status_code == 404


def test_bake_routes_refuse_what_the_manifest_does_not_list(api, marker_bake):
    bake_id = marker_bake.json()["id"]
    for path, status in ((f"/v1/bakes/{bake_id}/files/secret.txt", 404),
                         (f"/v1/bakes/{bake_id}/files/..%2Fmanifest.json", 404),
                         (f"/v1/bakes/{bake_id}/faces/qx.exr", 400),
                         ("/v1/bakes/../../etc/passwd/manifest.json", 404),
                         ("/v1/bakes/ABCDEF0123456789abcdef0123456789/manifest.json", 400),
                         ("/v1/bakes/0123456789abcdef0123456789abcdef/manifest.json", 404)):
        answer = api.get(path)
        assert answer.status_code == status, (path, answer.text)
        assert set(answer.json()) >= {"error", "detail"}


def test_preset_exposure_and_tonemap(api):
    answer = api.post("/v1/bakes", json={"scene": "cubemap_markers", "position": [0, 1, 0], "size": 8, "preset": "blender",
                                         "format": "png", "exposure": -2.0})
    assert answer.status_code == 201, answer.text
    manifest = answer.json()
    assert manifest["preset"]["name"] == "blender" and manifest["options"]["tonemap"] == "none"
    assert manifest["options"]["exposure"] == -2.0
    assert {"blender_latlong.exr", "blender_latlong.hdr", "README.txt", "px.png"} <= set(manifest["files"])
    readme = api.get(manifest["urls"]["files"]["README.txt"])
    assert readme.status_code == 200 and "Environment Texture" in readme.text
    for body in ({"preset": "maya"}, {"tonemap": "filmic"}, {"exposure": "1"}):
        refused = api.post("/v1/bakes", json={"scene": "cubemap_markers", "position": [0, 1, 0], "size": 8, **body})
        assert refused.status_code == 400, (body, refused.text)
