"""Triangle clusters: a reordering of the same triangles, with cones that never cull a triangle
that faces the capture point; the indirect command plan; the world-space cluster tables."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import SCENES
from renderer.culling.bounds import world_spheres
from renderer.culling.clusters import MIN_CLUSTERED_TRIANGLES, build_clusters
from renderer.culling.plan import MASK_BITS, backfacing, normal_transforms, plan_capture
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


def covered(commands: np.ndarray, calls, face_bit: int | None = None) -> list[tuple[int, int]]:
    """(draw, triangle) in submission order for the calls' commands, the draw read from each
    command's baseInstance (its instance row, above the face mask in layered commands, whose mask
    must have face_bit when given)."""
    out = []
    for call in calls:
        for first, count, base in commands[call.first:call.first + call.count][:, [2, 0, 4]].astype(np.int64):
            draw = base if face_bit is None else base >> MASK_BITS
            if face_bit is None or base & face_bit:
                out += [(int(draw), t) for t in range(first // 3, (first + count) // 3)]
    return out


def test_plan_submits_each_faces_triangles_once_in_order_for_every_strategy():
    """Random cluster masks: six passes and the layered pass send face f exactly the triangles
    of the clusters whose mask has bit f, in draw then triangle order, as few merged runs."""
    rng = np.random.default_rng(7)
    counts = rng.integers(1, 40, size=(3, 12))
    draw = np.repeat(np.arange(3), 12)
    first = np.concatenate([np.concatenate([[0], np.cumsum(c)[:-1]]) for c in counts])
    count = counts.ravel()
    masks = rng.choice([0, 1, 2, 3, 16, 48, 63], size=draw.size)
    per_face = plan_capture((draw, first, count, masks), range(6), layered=False, instanced=False)
    layered = plan_capture((draw, first, count, masks), range(6), layered=True, instanced=True, split_one_face=True)
    for f in range(6):
        expected = [(int(d), t) for d, a, n, m in zip(draw, first, count, masks) if m & (1 << f) for t in range(a, a + n)]
        assert covered(per_face.commands, [c for c in per_face.calls if c.face == f]) == expected
        assert covered(layered.commands, layered.calls, 1 << f) == expected
    # instanced commands draw one instance per face of their mask; one-face calls hold only such runs
    faces_in = [bin(int(m) & ((1 << MASK_BITS) - 1)).count("1") for m in layered.commands[:, 4]]
    assert list(layered.commands[:, 1]) == faces_in
    for call in layered.calls:
        assert call.one_face == all(n == 1 for n in faces_in[call.first:call.first + call.count])
    # adjacent clusters with one mask are one command
    # (equal baseInstance: one draw, one mask)
    assert all(layered.commands[k, 4] != layered.commands[k + 1, 4] or layered.commands[k, 2] + layered.commands[k, 0]
               != layered.commands[k + 1, 2] for k in range(len(layered.commands) - 1)
               if not any(c.first + c.count == k + 1 for c in layered.calls))


def test_plan_makes_one_call_per_group_and_names_each_commands_row():
    """Six draws in groups 0, 0, 0, 1, 1, 2: the layered pass is three calls, a face pass at most
    three, each command's baseInstance its draw (its instance row) above the face mask."""
    draw = np.arange(6)
    masks = np.array([1, 3, 1, 2, 1, 63])
    clustered = (draw, np.zeros(6, np.int64), np.full(6, 10), masks)
    groups = np.array([0, 0, 0, 1, 1, 2])
    layered = plan_capture(clustered, range(6), layered=True, instanced=True, groups=groups)
    assert [(c.draw, c.count) for c in layered.calls] == [(0, 3), (3, 2), (5, 1)]
    assert list(layered.commands[:, 4] >> MASK_BITS) == list(draw)
    assert list(layered.commands[:, 4] & ((1 << MASK_BITS) - 1)) == list(masks)
    per_face = plan_capture(clustered, range(6), layered=False, instanced=False, groups=groups)
    face0 = [c for c in per_face.calls if c.face == 0]
    assert [(c.draw, c.count) for c in face0] == [(0, 3), (4, 1), (5, 1)]
    assert list(per_face.commands[face0[0].first:face0[0].first + 3, 4]) == [0, 1, 2]


@pytest.mark.gl
def test_world_cluster_tables_are_shared_until_a_draw_moves(engine):
    """Captures of the same draws share one world-space table; a moved draw gets a new one whose
    spheres moved with it."""
    from dataclasses import replace

    from renderer.shading.draws import CaptureDraw

    loaded = engine.load(str(SCENES / "stress.usda"))
    frame = loaded.stage.evaluate(0.0)
    loaded.gpu.sync(frame)
    draws = [CaptureDraw(item, loaded.gpu.geometries[item.geometry_key], []) for item in frame.items]
    table = engine.capture._cluster_table(draws)
    assert engine.capture._cluster_table(list(draws)) is table
    moved_world = np.array(draws[0].item.world, np.float32)
    moved_world[:3, 3] += (1.0, 2.0, 3.0)
    moved = [CaptureDraw(replace(draws[0].item, world=moved_world), draws[0].geometry, [])] + draws[1:]
    moved_table = engine.capture._cluster_table(moved)
    assert moved_table is not table
    first = table.draw == 0
    np.testing.assert_allclose(moved_table.centres[first] - table.centres[first], [[1.0, 2.0, 3.0]] * first.sum(), atol=1e-5)
    np.testing.assert_array_equal(moved_table.centres[~first], table.centres[~first])


@pytest.mark.gl
def test_meshes_of_one_content_are_clustered_once_per_upload(engine):
    """The stress scene places copies of a few models with their own transforms: without a cache,
    an upload clusters each content once and its copies share the result, while meshes whose
    points or indices differ get their own."""
    from renderer.gpu_scene import GpuScene

    loaded = engine.load(str(SCENES / "stress.usda"))
    frame = loaded.stage.evaluate(0.0)
    scene = GpuScene(engine.ctx, engine.skinning)  # no cache
    try:
        scene.upload(frame)
        keys = sorted({item.geometry_key for item in frame.items})
        contents = {key: (frame.geometries[key].positions.tobytes(), frame.geometries[key].indices.tobytes()) for key in keys}
        by_content: dict[tuple, set[int]] = {}
        for key in keys:
            by_content.setdefault(contents[key], set()).add(id(scene.geometries[key].clusters))
        assert len(by_content) < len(keys) / 4, "the scene repeats its models"
        assert all(len(ids) == 1 for ids in by_content.values()), "one content, one clustering"
        assert len({i for ids in by_content.values() for i in ids}) == len(by_content), "other contents, their own"
        for key in keys:  # what the shared result holds is this mesh's triangles, reordered
            uploaded = np.frombuffer(scene.geometries[key].ibo.read(), np.uint32).reshape(-1, 3)
            original = np.asarray(frame.geometries[key].indices, np.uint32).reshape(-1, 3)
            assert sorted(map(tuple, uploaded.tolist())) == sorted(map(tuple, original.tolist()))
    finally:
        scene.release()
