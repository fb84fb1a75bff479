"""Committing items. A finished item's files are written atomically (temporary name, then rename)
into the output folder, then its record `.items/<index>.json` is created exclusively (a hard link,
which fails when it exists): the record is the commit, so an item is committed once even when two
workers raced to it, and a rerun or a restarted job skips every committed item."""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path
from typing import Any

from .spec import BatchSpec, ItemOutput

RECORDS_DIR = ".items"


class ItemStore:
    """The committed items of a batch folder: item files, then `.items/<index>.json` (the commit)."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)
        (self.folder / RECORDS_DIR).mkdir(parents=True, exist_ok=True)

    def record_path(self, index: int) -> Path:
        return self.folder / RECORDS_DIR / f"{index:06d}.json"

    def read(self, index: int) -> dict[str, Any] | None:
        try:
            return json.loads(self.record_path(index).read_text())
        except FileNotFoundError:
            return None

    def committed(self) -> dict[int, dict[str, Any]]:
        records: dict[int, dict[str, Any]] = {}
        for path in (self.folder / RECORDS_DIR).glob("[0-9]*.json"):
            record = json.loads(path.read_text())
            records[record["index"]] = record
        return records

    def commit(self, spec: BatchSpec, output: ItemOutput, **details: Any) -> dict[str, Any] | None:
        """Write the item's files, then create its record; None (and nothing changed but identical
        files rewritten) when the item was committed already."""
        from ..encode import atomic_target

        target = self.record_path(output.index)
        if target.exists():
            return None
        for name, data in output.files.items():
            path = self.folder / name
            path.parent.mkdir(parents=True, exist_ok=True)
            with atomic_target(path) as temporary, open(temporary, "wb") as out:
                out.write(data)
        item = spec.item(output.index)
        record = {"index": item.index, "time": item.time, "probe": item.probe, "path": item.path,
                  "files": sorted(output.files), "timings": output.timings, **details,
                  "finished_unix": round(time.time(), 3)}
        temporary = target.with_name(f".{target.name}.{os.getpid()}.{threading.get_ident()}")
        temporary.write_text(json.dumps(record, indent=1))
        try:
            os.link(temporary, target)  # exclusive: fails when another commit got there first
        except FileExistsError:
            return None
        finally:
            temporary.unlink()
        return record
