"""Reflection probes (SPEC §2): prims carrying `probe:` attributes, and the automatic probes of
reflective gprims that no authored probe's bounded influence box covers."""

from __future__ import annotations

import math

import numpy as np
from pxr import Usd

from .types import DrawItem, ProbeDef, Warnings
from .xform import transform_bounds, transform_points, translation_matrix

UPDATE_MODES = ("everyFrame", "once", "everyNFrames", "timeSliced")


def is_probe(prim: Usd.Prim) -> bool:
    return any(name.startswith("probe:") for name in prim.GetPropertyNames())


class _Reader:
    """Reads a probe's attributes with their defaults, noting each bad value as a warning."""

    def __init__(self, prim: Usd.Prim, warnings: Warnings):
        self.prim = prim
        self.warnings = warnings
        self.where = str(prim.GetPath())

    def raw(self, name: str):
        attr = self.prim.GetAttribute(f"probe:{name}")
        return attr.Get() if attr and attr.HasValue() else None

    def number(self, name: str, default, integer: bool, minimum: float, exclusive: bool = False):
        value = self.raw(name)
        if value is None:
            return default
        try:
            number = int(value) if integer else float(value)
            ok = math.isfinite(number) and (number > minimum if exclusive else number >= minimum)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            shown = f"{value:.7g}" if isinstance(value, float) else repr(value)  # float32 values without noise
            self.warnings.add(self.where, "probe", f"probe:{name} = {shown} is invalid; default {default} used")
            return default
        return number

    def box(self, low: str, high: str) -> tuple[np.ndarray | None, np.ndarray | None]:
        lo, hi = self.raw(low), self.raw(high)
        if lo is None and hi is None:
            return None, None
        if lo is None or hi is None:
            self.warnings.add(self.where, "probe", f"probe:{low} and probe:{high} must both be authored; box ignored")
            return None, None
        lo, hi = np.asarray(lo, np.float64).reshape(-1), np.asarray(hi, np.float64).reshape(-1)
        if lo.size != 3 or hi.size != 3 or not np.isfinite([*lo, *hi]).all() or (lo > hi).any():
            self.warnings.add(self.where, "probe", f"probe:{low} {lo.tolist()} / probe:{high} {hi.tolist()} is not a box; ignored")
            return None, None
        return lo.astype(np.float32), hi.astype(np.float32)


def read_probe(prim: Usd.Prim, world: np.ndarray, warnings: Warnings) -> ProbeDef:
    """An authored probe; `world` is the prim's local -> render-world matrix."""
    reader = _Reader(prim, warnings)
    box_min, box_max = reader.box("boxMin", "boxMax")
    influence_min, influence_max = reader.box("influenceMin", "influenceMax")
    if influence_min is None:
        influence_min, influence_max = box_min, box_max
    near = reader.number("near", 0.05, False, 0.0, exclusive=True)
    far = reader.number("far", 1000.0, False, near, exclusive=True)
    update = str(reader.raw("update") or "everyFrame")
    if update not in UPDATE_MODES:
        warnings.add(reader.where, "probe", f"probe:update {update!r} is not one of {', '.join(UPDATE_MODES)}; everyFrame used")
        update = "everyFrame"
    owner_rel = prim.GetRelationship("probe:owner")
    owners = owner_rel.GetForwardedTargets() if owner_rel else []
    return ProbeDef(
        path=reader.where,
        position=transform_points(world, np.zeros((1, 3)))[0].astype(np.float32),
        world=world.astype(np.float32),
        box_min=box_min,
        box_max=box_max,
        influence_min=influence_min,
        influence_max=influence_max,
        blend_distance=reader.number("blendDistance", 0.5, False, 0.0),
        priority=reader.number("priority", 0, True, -math.inf),
        resolution=reader.number("resolution", 256, True, 1),
        near=near,
        far=far,
        update=update,
        interval=reader.number("interval", 1, True, 1),
        owner=str(owners[0]) if owners else None,
    )


def _contains(probe: ProbeDef, point: np.ndarray) -> bool:
    """Is a render-world point inside the probe's influence box (tested in the probe's local space)?"""
    local = transform_points(np.linalg.inv(probe.world.astype(np.float64)), point[None, :])[0]
    return bool((local >= probe.influence_min).all() and (local <= probe.influence_max).all())


def automatic_probes(items: list[DrawItem], authored: list[ProbeDef]) -> list[ProbeDef]:
    """One probe per reflective item whose world bounding-box centre no bounded authored probe covers:
    at that centre, no proxy box, hidden from its own capture, shading that item only."""
    bounded = [p for p in authored if p.bounded]
    probes = []
    for item in items:
        if not item.reflective:
            continue
        centre = item.world_center.astype(np.float64)
        if any(_contains(p, centre) for p in bounded):
            continue
        probes.append(
            ProbeDef(
                path=item.path,
                position=centre.astype(np.float32),
                world=translation_matrix(centre).astype(np.float32),
                owner=item.path,
                automatic=True,
                applies_to=item.path,
            )
        )
    return probes


def probe_info(probe: ProbeDef, world_to_stage: np.ndarray) -> dict:
    """What `info` lists for a probe, in stage coordinates: the capture position and the axis-aligned
    bounds of the proxy box (exact unless the probe is rotated)."""
    position = transform_points(world_to_stage, probe.position[None, :].astype(np.float64))[0]
    box_min = box_max = None
    if probe.box_min is not None and probe.box_max is not None:
        to_stage = world_to_stage @ probe.world.astype(np.float64)
        lo, hi = transform_bounds(to_stage, probe.box_min, probe.box_max)
        box_min, box_max = _rounded(lo), _rounded(hi)
    return {
        "path": probe.path,
        "position": _rounded(position),
        "box_min": box_min,
        "box_max": box_max,
        "resolution": probe.resolution,
        "automatic": probe.automatic,
    }


def _rounded(vector) -> list[float]:
    """JSON numbers at float32 precision (7 significant digits), without float32 noise."""
    return [float(f"{float(v):.7g}") for v in vector]
