"""The triangle limit over HTTP counts what a frame draws: 1000 instanced spheres, 16 million
triangles at their finest level, render under the default limit of 5 million (a small frame draws
them at 64 segments, 4 million), and a server whose limit is below that answers 413."""

from __future__ import annotations

import pytest

from .support import decode

SPHERES = 1000
POSITIONS = ", ".join(f"({x}, {y}, 0)" for x in range(40) for y in range(25))
SCENE = f"""#usda 1.0
(
    upAxis = "Y"
)
def PointInstancer "Spheres"
{{
    rel prototypes = </Spheres/Ball>
    int[] protoIndices = [{", ".join(["0"] * SPHERES)}]
    point3f[] positions = [{POSITIONS}]
    def Sphere "Ball"
    {{
    }}
}}
""".encode()
FRAME = {"width": 64, "height": 40, "reflections": "none"}


def upload(base, client) -> str:
    answer = client.post(base + "/v1/scenes", files={"file": ("spheres.usda", SCENE, "application/octet-stream")})
    assert answer.status_code == 201, answer.text
    return answer.json()["id"]


def test_thousand_instanced_spheres_render_under_the_default_limit(api):
    scene = upload("", api)
    try:
        answer = api.render(scene, **FRAME)
        assert answer.status_code == 200, answer.text
        image = decode(answer.content, ".png")
        assert image.size == (64, 40)
    finally:
        api.delete(f"/v1/scenes/{scene}")


@pytest.mark.server_control
def test_a_limit_below_the_drawn_triangles_answers_413(start_server):
    import httpx

    server = start_server(max_triangles=3_000_000)
    with httpx.Client(timeout=120) as client:
        scene = upload(server.url, client)
        answer = client.post(server.url + "/v1/render", json={"scene": scene, **FRAME})
    assert answer.status_code == 413, answer.text
    assert "3968000 triangles" in answer.json()["detail"]
