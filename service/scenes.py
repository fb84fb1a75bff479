"""Scene names → files. A bundled scene is a file stem in the scenes folder (its asset root is that
folder); an uploaded scene is `u-<16 hex>` under data/uploads (its asset root is its own folder).
Names are looked up in listings, never joined into paths."""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

from .errors import ApiError
from .storage import SCENE_EXTENSIONS, UploadStore


@dataclass(frozen=True)
class SceneRef:
    id: str
    source: str  # "bundled" | "uploaded"
    path: Path
    asset_root: Path


class SceneCatalog:
    def __init__(self, scenes_dir: Path, uploads: UploadStore):
        self.scenes_dir = scenes_dir
        self.uploads = uploads
        self._bundled_info: dict[str, tuple[tuple, dict]] = {}  # id → (file stat key, info)
        self._hashes: dict[Path, tuple[tuple, str]] = {}  # file → (stat key, sha256)

    def bundled(self) -> dict[str, Path]:
        """Stem → file; where one stem has several files, .usda wins over .usdc over .usdz."""
        found: dict[str, Path] = {}
        for extension in reversed(SCENE_EXTENSIONS):
            for path in self.scenes_dir.glob(f"*{extension}"):
                if path.is_file():
                    found[path.stem] = path
        return dict(sorted(found.items()))

    def resolve(self, scene_id: str) -> SceneRef:
        if scene_id.startswith("u-"):
            record = self.uploads.find(scene_id)
            if record is not None:
                return SceneRef(scene_id, "uploaded", record[0], self.uploads.root / scene_id)
        else:
            path = self.bundled().get(scene_id)
            if path is not None:
                return SceneRef(scene_id, "bundled", path, self.scenes_dir)
        raise ApiError(404, f"no scene named {scene_id!r} (GET /v1/scenes lists them)")

    def all(self) -> list[SceneRef]:
        refs = [SceneRef(stem, "bundled", path, self.scenes_dir) for stem, path in self.bundled().items()]
        refs += [SceneRef(upload_id, "uploaded", path, self.uploads.root / upload_id)
                 for upload_id, path, _ in self.uploads.list()]
        return refs

    def version(self, ref: SceneRef) -> str:
        """Content version for ETags: an upload's id is its hash; a bundled file is hashed (cached
        by mtime and size)."""
        if ref.source == "uploaded":
            return ref.id
        key = _stat_key(ref.path)
        cached = self._hashes.get(ref.path)
        if cached is None or cached[0] != key:
            digest = hashlib.sha256()
            with open(ref.path, "rb") as source:
                while chunk := source.read(1024 * 1024):
                    digest.update(chunk)
            cached = (key, digest.hexdigest())
            self._hashes[ref.path] = cached
        return cached[1]

    def cached_info(self, ref: SceneRef) -> dict | None:
        if ref.source == "uploaded":
            record = self.uploads.find(ref.id)
            return record[1] if record else None
        cached = self._bundled_info.get(ref.id)
        return cached[1] if cached and cached[0] == _stat_key(ref.path) else None

    def remember_info(self, ref: SceneRef, info: dict) -> None:
        if ref.source == "bundled":
            self._bundled_info[ref.id] = (_stat_key(ref.path), info)


def _stat_key(path: Path) -> tuple:
    try:
        stat = os.stat(path)
    except OSError:
        return (0, 0)
    return (stat.st_mtime_ns, stat.st_size)
