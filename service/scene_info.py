"""Scenes with what `info` prints: asked of a worker once and cached by the catalog, with the scene's
folder left out of every answer (answers name no server paths)."""

from __future__ import annotations

from pathlib import Path

from .deps import Services
from .errors import ApiError, strip_folder
from .scenes import SceneRef
from .schemas import SceneEntry


async def scene_entries(services: Services, refs: list[SceneRef], request_id: str) -> list[SceneEntry]:
    """Entries with `info`, asking one worker (in one job) for the scenes not cached yet."""
    infos = {ref.id: services.catalog.cached_info(ref) for ref in refs}
    missing = [ref for ref in refs if infos[ref.id] is None]
    errors: dict[str, dict] = {}
    if missing:
        result = await services.run("info", {"scenes": [
            {"key": ref.id, "scene_path": str(ref.path), "asset_root": str(ref.asset_root)} for ref in missing]},
            request_id)
        by_id = {ref.id: ref for ref in missing}
        for answer in result.value["scenes"]:
            if "info" in answer:
                info = public_info(answer["info"], by_id[answer["key"]].asset_root)
                infos[answer["key"]] = info
                services.catalog.remember_info(by_id[answer["key"]], info)
            else:
                errors[answer["key"]] = answer["error"]
    return [SceneEntry(id=ref.id, source=ref.source, **(infos[ref.id] or {}),
                       error=_error_body(errors[ref.id], ref) if ref.id in errors else None) for ref in refs]


def public_info(info: dict, folder: Path) -> dict:
    """A worker's `info` with the scene's folder left out of the warnings: answers name no server paths."""
    warnings = [{**warning, "detail": strip_folder(warning["detail"], str(folder))} for warning in info["warnings"]]
    return {**info, "warnings": warnings}


def _error_body(error: dict, ref: SceneRef) -> dict:
    body = ApiError.from_worker(error["category"], error["message"], error.get("problems"))
    folder = str(ref.asset_root)
    return {"error": body.code, "detail": strip_folder(body.detail, folder), "status": body.status,
            "problems": [strip_folder(problem, folder) for problem in body.problems or []]}


async def scene_entry(scene: str, services: Services, request_id: str) -> SceneEntry:
    """One scene's entry by id; 404 for an unknown id, the scene's own error (422 …) when it cannot be read."""
    [entry] = await scene_entries(services, [services.catalog.resolve(scene)], request_id)
    if entry.error:
        raise ApiError(entry.error["status"], entry.error["detail"], code=entry.error["error"],
                       problems=entry.error["problems"] or None)
    return entry
