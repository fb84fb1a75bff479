"""Subdivision (SPEC §2): an authored catmullClark or loop mesh is refined, its refined points
follow the subdivision rules and approach the limit surface; an unauthored scheme keeps the cage."""

from __future__ import annotations

import numpy as np

from renderer.scene import open_scene
from renderer.scene.subdivision import REFINE_LEVEL, refine

CUBE_POINTS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], np.float64)
CUBE_FACES = np.array([[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1], [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]])


def cube_scene(tmp_path, scheme: str | None) -> str:
    points = ", ".join(f"({x:g}, {y:g}, {z:g})" for x, y, z in CUBE_POINTS)
    authored = f'uniform token subdivisionScheme = "{scheme}"' if scheme else ""
    path = tmp_path / f"cube_{scheme}.usda"
    path.write_text(f"""#usda 1.0
def Mesh "Cube"
{{
    int[] faceVertexCounts = [4, 4, 4, 4, 4, 4]
    int[] faceVertexIndices = [{", ".join(map(str, CUBE_FACES.ravel()))}]
    point3f[] points = [{points}]
    {authored}
}}
""")
    return str(path)


def quad_limit(points: np.ndarray, counts: np.ndarray, indices: np.ndarray, vertex: int) -> np.ndarray:
    """Catmull-Clark limit position of an interior vertex of valence n in an all-quad mesh:
    (n²·v + 4·Σ edge neighbours + Σ diagonal neighbours) / (n·(n + 5))."""
    quads = indices.reshape(-1, 4)
    at = np.argwhere(quads == vertex)
    n = len(at)
    edge = {int(quads[f, (k + 1) % 4]) for f, k in at} | {int(quads[f, (k - 1) % 4]) for f, k in at}
    diagonal = [int(quads[f, (k + 2) % 4]) for f, k in at]
    return (n * n * points[vertex] + 4 * points[list(edge)].sum(0) + points[diagonal].sum(0)) / (n * (n + 5))


def test_one_catmull_clark_step_follows_the_rules():
    (step,) = refine(np.full(6, 4), CUBE_FACES.ravel(), 8, "catmullClark", 1)
    refined = step.refine_points(CUBE_POINTS)
    # vertex rule (F + 2R + (n − 3)V)/n at the corner (1, 1, 1), n = 3: F = 1/3, R = 2/3 -> 5/9
    np.testing.assert_allclose(refined[7], [5 / 9] * 3)
    np.testing.assert_allclose(refined[8:14], CUBE_POINTS[CUBE_FACES].mean(axis=1))  # face points: centroids
    # edge rule (v0 + v1 + f0 + f1)/4: the edge (1,1,-1)-(1,1,1) -> (3/4, 3/4, 0)
    assert np.isclose(refined[14:], [0.75, 0.75, 0.0]).all(axis=1).any()
    assert step.counts.tolist() == [4] * 24


def test_a_refined_cube_approaches_its_limit_surface(tmp_path):
    geometry = open_scene(cube_scene(tmp_path, "catmullClark")).evaluate(0).geometries["/Cube"]
    assert geometry.triangle_count == 6 * 4**REFINE_LEVEL * 2
    limit = quad_limit(CUBE_POINTS, np.full(6, 4), CUBE_FACES.ravel(), 7)
    steps = refine(np.full(6, 4), CUBE_FACES.ravel(), 8, "catmullClark", REFINE_LEVEL + 1)
    points = CUBE_POINTS
    for step in steps:
        points = step.refine_points(points)
        # the corner's limit is the same from every level (the limit rule and the refinement agree)
        np.testing.assert_allclose(quad_limit(points, step.counts, step.indices, 7), limit, atol=1e-12)
    # the drawn corner lies near its limit point; the corners' limits are the surface's nearest points
    corner = geometry.positions[np.argmax(geometry.positions.sum(axis=1))]
    assert np.linalg.norm(corner - limit) < 0.05
    radius = np.linalg.norm(geometry.positions, axis=1)
    assert np.linalg.norm(limit) < radius.min() and radius.max() < 1.0


def test_loop_refines_triangles_and_unauthored_schemes_keep_the_cage(tmp_path):
    cage = open_scene(cube_scene(tmp_path, None))
    assert cage.evaluate(0).geometries["/Cube"].triangle_count == 12
    assert not cage.warnings
    tetra = tmp_path / "tetra.usda"
    tetra.write_text("""#usda 1.0
def Mesh "T"
{
    int[] faceVertexCounts = [3, 3, 3, 3]
    int[] faceVertexIndices = [0, 1, 2, 0, 3, 1, 0, 2, 3, 1, 3, 2]
    point3f[] points = [(1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1)]
    uniform token subdivisionScheme = "loop"
}
""")
    geometry = open_scene(str(tetra)).evaluate(0).geometries["/T"]
    assert geometry.triangle_count == 4 * 4**REFINE_LEVEL
    # Loop's vertex rule shrinks the valence-3 tips: (1 − 3β)·v + β·Σ neighbours, β = 3/16
    radius = np.linalg.norm(geometry.positions, axis=1)
    assert radius.max() < np.sqrt(3) * 0.5 and radius.min() > 0.2
