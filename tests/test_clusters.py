"""Triangle clusters: a reordering of the same triangles, with cones that never cull a triangle
that faces the capture point."""

from __future__ import annotations

import numpy as np

from renderer.cubemap.clusters import MIN_CLUSTERED_TRIANGLES, build_clusters
from renderer.cubemap.culling import backfacing, normal_transforms, world_spheres
from renderer.scene.shapes import sphere


def sphere_mesh():
    arrays = sphere(1.0)
    return np.asarray(arrays.positions, np.float64), np.asarray(arrays.indices, np.int64).reshape(-1, 3)


def test_clusters_reorder_the_same_triangles_and_cover_them_once():
    positions, indices = sphere_mesh()
    assert indices.shape[0] >= MIN_CLUSTERED_TRIANGLES
    reordered, clusters = build_clusters(positions, indices)
    assert sorted(map(tuple, reordered.tolist())) == sorted(map(tuple, indices.tolist()))
    assert clusters.first[0] == 0 and np.all(clusters.first[1:] == clusters.first[:-1] + clusters.count[:-1])
    assert clusters.first[-1] + clusters.count[-1] == indices.shape[0]


def test_backfacing_clusters_hold_only_triangles_that_face_away():
    """From a point outside the sphere, every triangle of a culled cluster faces away, and a good
    share of the far side is culled."""
    positions, indices = sphere_mesh()
    reordered, clusters = build_clusters(positions, indices)
    model = np.diag([2.0, 2.0, 2.0, 1.0])
    model[:3, 3] = (0.5, -1.0, 0.25)
    eye = np.array([6.0, 1.0, -2.0])
    models = np.repeat(model[None], clusters.first.size, axis=0)
    centres, radii = world_spheres(models, clusters.centre, clusters.radius)
    normal_axes, widening = normal_transforms(model[None])
    culled = backfacing(centres, radii, clusters.cone_axis @ normal_axes[0], clusters.cone_angle + widening[0], eye)
    world = positions @ model[:3, :3].T + model[:3, 3]
    corners = world[reordered.astype(np.int64)]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    away = np.einsum("ij,ij->i", normals, corners.mean(axis=1) - eye) > 0
    for first, count in zip(clusters.first[culled], clusters.count[culled]):
        assert np.all(away[first:first + count])
    culled_triangles = clusters.count[culled].sum()
    assert culled_triangles > 0.25 * indices.shape[0], "about half the sphere faces away"
