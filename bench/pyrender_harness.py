"""Runs in bench/.pyrender-venv (pyrender from PyPI, PYOPENGL_PLATFORM=egl), never in the project's
environment: renders the triangles bench/pyrender_frame.py exported (an .npz of world-space meshes,
the camera and the DistantLight) with pyrender's OffscreenRenderer (4x MSAA), colour + depth read
back. Reads one line per frame on stdin and answers that frame's wall time in ms on stdout."""

from __future__ import annotations

import sys
import time

import numpy as np
import pyrender
import trimesh


def main(path: str) -> None:
    data = np.load(path)
    width, height = int(data["size"][0]), int(data["size"][1])
    scene = pyrender.Scene(ambient_light=np.zeros(3), bg_color=np.zeros(4))
    for k in range(int(data["count"])):
        mesh = trimesh.Trimesh(vertices=data[f"positions{k}"], faces=data[f"indices{k}"],
                               vertex_normals=data[f"normals{k}"], process=False)
        material = pyrender.MetallicRoughnessMaterial(baseColorFactor=[*data[f"color{k}"], 1.0], metallicFactor=0.0,
                                                      roughnessFactor=0.5)
        scene.add(pyrender.Mesh.from_trimesh(mesh, material=material, smooth=True), pose=data[f"world{k}"])
    camera = pyrender.PerspectiveCamera(yfov=float(data["yfov"]), aspectRatio=width / height,
                                        znear=float(data["near"]), zfar=float(data["far"]))
    scene.add(camera, pose=data["camera_world"])
    scene.add(pyrender.DirectionalLight(color=np.ones(3), intensity=float(data["light_intensity"])),
              pose=data["light_world"])
    renderer = pyrender.OffscreenRenderer(width, height)
    print("ready", flush=True)
    for _ in sys.stdin:
        start = time.perf_counter()
        color, depth = renderer.render(scene)  # colour and depth, read back
        assert color.shape[:2] == (height, width) and depth.shape == (height, width)
        print(f"{(time.perf_counter() - start) * 1e3:.3f}", flush=True)
    renderer.delete()


if __name__ == "__main__":
    main(sys.argv[1])
