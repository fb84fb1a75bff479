"""A probe bake's output once its capture is done (SPEC §4): the sky-composited faces read back
(per mip level with --mips), SH9, the layout's files and manifest.json."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .cubemap.sh import radiance_sh9
from .encode import write_bake
from .engine_files import write_preset
from .gl.framebuffer import CubeTarget
from .gl.timing import PhaseTimer
from .manifest import build_manifest, provenance, provenance_attributes, write_manifest
from .options import BakeOptions
from .probes.system import ProbeSystem, composite_sky, sky_at_texels
from .scene.types import ProbeDef, SceneFrame


def read_probe_levels(probes: ProbeSystem, path: str, sky_filtered: CubeTarget | None, mips: bool) -> list[np.ndarray]:
    """Probe `path`'s latest round sky-composited (rgb + sky (1 - a)), per mip level (level 0 only
    without mips); mip m takes the sky's level m (L_sky - 1) / (L - 1)."""
    gpu = probes.probes[path]
    index = probes.current
    if not mips:
        return [composite_sky(gpu.targets[index].read_faces(), probes.sky_at(gpu.size))]
    filtered = gpu.filtered[index]
    assert filtered is not None and sky_filtered is not None  # with mips, the probe and the sky are prefiltered
    levels = []
    for level in range(filtered.levels):
        sky_level = min(level * (sky_filtered.levels - 1) // max(1, filtered.levels - 1), sky_filtered.levels - 1)
        side = filtered.level_size(level)
        levels.append(composite_sky(filtered.read_level(level), sky_at_texels(sky_filtered.read_level(sky_level), side)))
    return levels


def write_probe_bake(out_dir: Path, levels: list[np.ndarray], options: BakeOptions, probe: ProbeDef, frame: SceneFrame,
                     scene_path: Path, size: int, stage_up_axis: str, used: dict, timer: PhaseTimer,
                     gl_renderer: str, filament_levels: list[np.ndarray] | None = None) -> dict:
    """Write the layout's and the preset's files (the encode phase of `timer`) and manifest.json into `out_dir`,
    positions and boxes in stage coordinates; returns the manifest. `used`: what the bake chose where
    the options left it open (`strategy_used`, `fallback_light_used`) and the scene's warning count
    (`scene_warnings`), recorded beside the options; `filament_levels`: the filament preset's own
    prefiltered chain (engine_files.write_preset)."""
    pixel_type = "float" if options.float32 else "half"
    stage_from_world = np.linalg.inv(np.asarray(frame.stage_to_world, np.float64))
    position_stage = (stage_from_world @ np.append(np.asarray(probe.position, np.float64), 1.0))[:3]
    prov = provenance(gl_renderer)
    attributes = {"probe:scene": scene_path.name, "probe:time": float(frame.time),
                  "probe:prim": probe.path, **provenance_attributes(prov)}
    encode_start = time.perf_counter()
    sh9 = radiance_sh9(levels[0])
    files = write_bake(out_dir, levels, options.layout, options.format, pixel_type, attributes,
                       exposure=options.exposure, tonemap=options.tonemap)
    files += write_preset(out_dir, levels, options.preset, sh9, pixel_type, attributes,
                          exposure=options.exposure, tonemap=options.tonemap, filament_levels=filament_levels)
    timer.add("encode", (time.perf_counter() - encode_start) * 1e3)
    timer.finish()
    boxes = (probe.box_min, probe.box_max) if probe.box_min is not None else None
    influence = (probe.influence_min, probe.influence_max) if probe.bounded else None
    manifest = build_manifest(
        scene=scene_path.stem, time_code=frame.time, probe_path=None if probe.path.startswith("<") else probe.path,
        position=position_stage, face_size=size, layout=options.layout, pixel_type=pixel_type,
        sh9=sh9, files=files + ["manifest.json"], proxy_box=boxes, influence_box=influence,
        box_transform=(stage_from_world @ np.asarray(probe.world, np.float64)).T.ravel(),
        stage_up_axis=stage_up_axis, mip_count=len(levels),
        phases_ms={k: round(v, 3) for k, v in timer.cpu_ms.items() if "." not in k}, parts_ms=timer.parts(),
        options={**options.as_dict(), **used}, provenance_info=prov, preset=options.preset)
    write_manifest(out_dir, manifest)
    return manifest
