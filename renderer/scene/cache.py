"""A content-addressed cache of processed scene data on disk: each entry is one file of named arrays
(`pack`: a JSON index, then the arrays' bytes, with their sha256; no pickles) under a key that hashes what the data came from (layers, asset files or arrays) and
CACHE_FORMAT. Entries are written to a temporary file and renamed into place (concurrent writers
of one key write the same bytes, and a reader never sees half an entry); the least recently read
or written entries are removed while the folder holds more than its bound. An entry that does
not read back is logged, removed and built again."""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np

CACHE_FORMAT = 1  # raise whenever what an entry holds, or how it is computed, changes
DEFAULT_CACHE_BYTES = 2 << 30
CACHE_DIR_ENV = "PROBE_RENDER_CACHE"  # the CLI's cache folder when --cache-dir is not given
ENTRY_SUFFIX = ".scene-cache"
MAGIC = b"PRSCACHE"

log = logging.getLogger(__name__)


def content_key(kind: str, parts: Iterable[bytes | str]) -> str:
    """sha256 of CACHE_FORMAT, the entry's kind and its inputs, in hex."""
    digest = hashlib.sha256(f"{CACHE_FORMAT}\0{kind}".encode())
    for part in parts:
        data = part.encode() if isinstance(part, str) else part
        digest.update(len(data).to_bytes(8, "little"))
        digest.update(data)
    return digest.hexdigest()


def file_digest(path: str) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def pack(arrays: dict[str, np.ndarray]) -> bytes:
    """MAGIC, the index's length (8 bytes, little-endian), the JSON index {"sha256": of the data,
    "arrays": {name: [dtype, shape, offset]}}, then every array's C-order bytes."""
    index: dict[str, list] = {}
    blobs = []
    offset = 0
    for name, value in arrays.items():
        value = np.asarray(value, order="C")  # (ascontiguousarray would make a 0-d array 1-d)
        if value.dtype.hasobject:
            raise TypeError(f"{name}: object arrays are not cached")
        index[name] = [value.dtype.str, list(value.shape), offset]
        blobs.append(value.tobytes())
        offset += value.nbytes
    data = b"".join(blobs)
    header = json.dumps({"sha256": hashlib.sha256(data).hexdigest(), "arrays": index}).encode()
    return MAGIC + len(header).to_bytes(8, "little") + header + data


def unpack(blob: bytes) -> dict[str, np.ndarray]:
    """`pack`'s arrays; ValueError when `blob` is not what pack wrote."""
    if blob[:len(MAGIC)] != MAGIC:
        raise ValueError("not a scene cache entry")
    start = len(MAGIC) + 8
    length = int.from_bytes(blob[len(MAGIC):start], "little")
    header = json.loads(blob[start:start + length])
    data = memoryview(blob)[start + length:]
    if hashlib.sha256(data).hexdigest() != header["sha256"]:
        raise ValueError("checksum mismatch")
    arrays = {}
    for name, (dtype, shape, offset) in header["arrays"].items():
        dtype = np.dtype(dtype)
        count = math.prod(shape)
        arrays[name] = np.frombuffer(data, dtype, count, offset).reshape(tuple(shape)).copy()  # writable, as built
    return arrays


class SceneCache:
    """Entries in `folder`, at most `max_bytes` of them."""

    def __init__(self, folder: str | os.PathLike, max_bytes: int = DEFAULT_CACHE_BYTES):
        self.folder = Path(folder)
        self.max_bytes = max_bytes
        self.hits = 0
        self.misses = 0

    def _path(self, key: str) -> Path:
        return self.folder / f"{key}{ENTRY_SUFFIX}"

    def get(self, key: str) -> dict[str, np.ndarray] | None:
        """The entry's arrays, or None when there is none or it does not read back (then removed)."""
        path = self._path(key)
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            self.misses += 1
            return None
        try:
            arrays = unpack(data)
        except (ValueError, TypeError, KeyError) as error:
            self.hits += 1  # discard counts it a miss
            self.discard(key, str(error))
            return None
        os.utime(path)  # most recently used
        self.hits += 1
        return arrays

    def discard(self, key: str, reason: str) -> None:
        """Remove an entry that read back but does not hold what it should."""
        log.warning("scene cache: entry %s is corrupt (%s); building it again", self._path(key).name, reason)
        self._path(key).unlink(missing_ok=True)
        self.hits -= 1
        self.misses += 1

    def put(self, key: str, arrays: dict[str, np.ndarray]) -> None:
        """Write the entry (temporary file, then an atomic rename), then keep within the bound."""
        temporary: str | None = None
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            handle, temporary = tempfile.mkstemp(dir=self.folder, prefix=f".{key[:16]}.", suffix=".tmp")
            with os.fdopen(handle, "wb") as file:
                file.write(pack(arrays))
            os.replace(temporary, self._path(key))
        except OSError as error:  # a full or read-only disk: the scene loads without its cache
            log.warning("scene cache: cannot write %s (%s)", self._path(key).name, error)
            if temporary is not None:
                Path(temporary).unlink(missing_ok=True)
            return
        self.evict()

    def evict(self) -> None:
        """Remove the least recently used entries while the folder holds more than max_bytes."""
        entries = []
        for path in self.folder.glob(f"*{ENTRY_SUFFIX}"):
            try:
                stat = path.stat()
            except FileNotFoundError:  # removed by another process meanwhile
                continue
            entries.append((stat.st_mtime_ns, stat.st_size, path))
        total = sum(size for _, size, _ in entries)
        for _, size, path in sorted(entries):
            if total <= self.max_bytes:
                break
            path.unlink(missing_ok=True)
            total -= size

    @property
    def nbytes(self) -> int:
        return sum(path.stat().st_size for path in self.folder.glob(f"*{ENTRY_SUFFIX}")) if self.folder.exists() else 0
