"""What the service keeps on disk under the data folder:

  data/bakes/<32 hex>/        one finished bake: its files and manifest.json
  data/uploads/u-<16 hex>/    one uploaded scene: info.json and scene.<ext>, or files/ (an unpacked .zip)
  data/*/.staging-*/          work in progress, never listed; renamed into place when complete

A bake or upload appears only by an atomic rename of its complete folder, so nothing partial is ever
visible; a full disk (ENOSPC) answers 507 and leaves nothing behind.
"""

from __future__ import annotations

import builtins
import contextlib
import errno
import hashlib
import json
import logging
import os
import re
import secrets
import shutil
import stat
import time
import zipfile
from collections.abc import Iterator
from pathlib import Path, PurePosixPath

from .errors import ApiError

log = logging.getLogger("service.storage")

BAKE_ID_PATTERN = r"^[0-9a-f]{32}$"
UPLOAD_ID_PATTERN = r"^u-[0-9a-f]{16}$"
SCENE_EXTENSIONS = (".usda", ".usdc", ".usdz", ".usd")
UPLOAD_EXTENSIONS = (*SCENE_EXTENSIONS, ".zip")
UNPACKED_FOLDER = "files"
# A .zip upload: at most this many entries, unpacked to at most this many times the upload limit in all,
# and no entry over a MiB unpacked more than MAX_RATIO times its compressed size.
MAX_ARCHIVE_ENTRIES = 1000
UNPACKED_FACTOR = 8
MAX_RATIO = 200
FACE_NAMES = ("px", "nx", "py", "ny", "pz", "nz")
STAGING_PREFIX = ".staging-"
COPY_CHUNK = 1024 * 1024
MAX_NAME_LENGTH = 255


def no_space_error(error: OSError, what: str) -> ApiError:
    return ApiError(507, f"no space left on the device to store {what}", code="insufficient_storage")


def write_json_atomically(path: Path, value: dict) -> None:
    temporary = path.with_name(f".{path.name}.{secrets.token_hex(4)}")
    temporary.write_text(json.dumps(value, indent=2, sort_keys=False))
    os.replace(temporary, path)


def _plain_file(path: Path) -> bool:
    """A regular file that is not a symbolic link: nothing planted in the data folder is followed."""
    return path.is_file() and not path.is_symlink()


def remove_tree(path: Path) -> None:
    shutil.rmtree(path, ignore_errors=True)



@contextlib.contextmanager
def removed_on_failure(staging: Path, what: str) -> Iterator[None]:
    """Run the block; if it raises, remove the staging folder first. A full disk answers 507 naming
    `what` (no_space_error); any other OSError and every ApiError pass through."""
    try:
        yield
    except OSError as error:
        remove_tree(staging)
        if error.errno == errno.ENOSPC:
            raise no_space_error(error, what) from None
        raise
    except ApiError:
        remove_tree(staging)
        raise

class BakeStore:
    def __init__(self, root: Path, retention_count: int, retention_age_s: float):
        self.root = root
        self.retention_count = retention_count
        self.retention_age_s = retention_age_s

    def prepare(self) -> None:
        self.root.mkdir(parents=True, exist_ok=True)
        for leftover in self.root.glob(STAGING_PREFIX + "*"):
            remove_tree(leftover)
        self.apply_retention()

    def new_staging(self) -> tuple[str, Path]:
        bake_id = secrets.token_hex(16)
        staging = self.root / f"{STAGING_PREFIX}{bake_id}"
        try:
            staging.mkdir()
        except OSError as error:
            if error.errno == errno.ENOSPC:
                raise no_space_error(error, "a bake") from None
            raise
        return bake_id, staging

    def commit(self, bake_id: str, staging: Path, manifest: dict) -> dict:
        """Add the id and download URLs to the manifest, write it, move the bake into place."""
        files = list(manifest.get("files", []))
        if "manifest.json" not in files:
            files.append("manifest.json")
        base = f"/v1/bakes/{bake_id}"
        manifest = dict(manifest, id=bake_id, files=files)
        manifest["urls"] = {
            "manifest": f"{base}/manifest.json",
            "zip": f"{base}.zip",
            "files": {name: f"{base}/files/{name}" for name in files},
            "faces": {face: f"{base}/faces/{face}.exr" for face in FACE_NAMES if f"{face}.exr" in files},
        }
        with removed_on_failure(staging, "the bake"):
            missing = [name for name in files if name != "manifest.json" and not (staging / name).is_file()]
            if missing:
                raise ApiError(500, f"the bake did not write {', '.join(missing)}", code="internal")
            write_json_atomically(staging / "manifest.json", manifest)
            os.rename(staging, self.root / bake_id)
        self.apply_retention()
        return manifest

    def folder(self, bake_id: str) -> Path:
        folder = self.root / bake_id
        if not re.match(BAKE_ID_PATTERN, bake_id) or not _plain_file(folder / "manifest.json") or folder.is_symlink():
            raise ApiError(404, f"no bake {bake_id}")
        return folder

    def manifest(self, bake_id: str) -> dict:
        try:
            return json.loads((self.folder(bake_id) / "manifest.json").read_text())
        except FileNotFoundError:  # deleted in between
            raise ApiError(404, f"no bake {bake_id}") from None

    def file(self, bake_id: str, name: str) -> Path:
        """A file the bake's manifest lists, and only such a file."""
        manifest = self.manifest(bake_id)
        path = self.root / bake_id / name
        if name not in manifest.get("files", []) or Path(name).name != name or not _plain_file(path):
            raise ApiError(404, f"bake {bake_id} has no file {name!r} (it has {', '.join(manifest.get('files', []))})")
        return path

    def list(self) -> list[dict]:
        """Every bake, newest first: id, creation time, and the manifest's summary fields."""
        entries = []
        for folder in self.root.iterdir():
            if not re.match(BAKE_ID_PATTERN, folder.name) or folder.is_symlink():
                continue
            try:
                manifest_path = folder / "manifest.json"
                created = manifest_path.stat().st_mtime
                manifest = json.loads(manifest_path.read_text())
            except (OSError, ValueError):
                continue
            entries.append({
                "id": folder.name,
                "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(created)),
                "created_unix": created,
                "scene": manifest.get("scene"),
                "probe": manifest.get("probe"),
                "layout": manifest.get("layout"),
                "face_size": manifest.get("face_size"),
                "files": manifest.get("files", []),
                "manifest_url": f"/v1/bakes/{folder.name}/manifest.json",
            })
        entries.sort(key=lambda entry: entry["created_unix"], reverse=True)
        return entries

    def delete(self, bake_id: str) -> None:
        folder = self.folder(bake_id)
        doomed = self.root / f"{STAGING_PREFIX}deleted-{bake_id}-{secrets.token_hex(4)}"
        try:
            os.rename(folder, doomed)  # disappears at once; the files go after
        except FileNotFoundError:
            raise ApiError(404, f"no bake {bake_id}") from None
        remove_tree(doomed)

    def apply_retention(self) -> builtins.list[str]:  # `list` here is the method above
        """Delete bakes beyond the newest `retention_count` and those older than `retention_age_s`."""
        entries = self.list()
        now = time.time()
        doomed = []
        for rank, entry in enumerate(entries):
            too_many = self.retention_count and rank >= self.retention_count
            too_old = self.retention_age_s and now - entry["created_unix"] > self.retention_age_s
            if too_many or too_old:
                doomed.append(entry["id"])
        for bake_id in doomed:
            try:
                self.delete(bake_id)
            except ApiError:
                pass
        if doomed:
            log.info("retention removed %d bakes", len(doomed))
        return doomed


class UploadStore:
    def __init__(self, root: Path):
        self.root = root

    def prepare(self) -> None:
        self.root.mkdir(parents=True, exist_ok=True)
        for leftover in self.root.glob(STAGING_PREFIX + "*"):
            remove_tree(leftover)

    def receive(self, source, extension: str, limit: int) -> tuple[str, Path, Path]:
        """Copy an uploaded file (a binary file object) into a staging folder, hashing as it goes and
        refusing it (413) once it passes `limit` bytes. Returns (upload id, staging folder, file)."""
        staging = self.root / f"{STAGING_PREFIX}{secrets.token_hex(8)}"
        target = staging / f"scene{extension}"
        digest = hashlib.sha256()
        size = 0
        with removed_on_failure(staging, "the upload"):
            staging.mkdir()
            with open(target, "wb") as out:
                while chunk := source.read(COPY_CHUNK):
                    size += len(chunk)
                    if size > limit:
                        raise ApiError(413, f"the upload is larger than the limit of {limit} bytes")
                    digest.update(chunk)
                    out.write(chunk)
        if size == 0:
            remove_tree(staging)
            raise ApiError(400, "the uploaded file is empty", code="bad_request")
        return "u-" + digest.hexdigest()[:16], staging, target

    def unpack(self, staging: Path, archive: Path, root: str | None, limit: int) -> Path:
        """Unpack a .zip upload into staging/files and remove it; returns its root layer: `root` (a name
        in the archive), else the one layer at the top (of the one folder everything is in, if any).
        Refuses (400, 413; the staging folder removed) unsafe names, links and other non-files,
        duplicates, names equal but for case, and archives too large unpacked."""
        with removed_on_failure(staging, "the upload"):
            try:
                with zipfile.ZipFile(archive) as opened:
                    names = _checked_members(opened, limit * UNPACKED_FACTOR)
                    root_name = _root_layer(names, root)
                    for info in opened.infolist():
                        _extract(opened, info, staging / UNPACKED_FOLDER)
            except zipfile.BadZipFile as error:
                raise ApiError(400, f"the upload is not a readable .zip archive ({error})", code="bad_request") from None
            archive.unlink()
        return staging / UNPACKED_FOLDER / root_name

    def find(self, upload_id: str) -> tuple[Path, dict] | None:
        """(scene file, stored info) of a committed upload, or None."""
        if not re.match(UPLOAD_ID_PATTERN, upload_id):
            return None
        folder = self.root / upload_id
        try:
            record = json.loads((folder / "info.json").read_text())
        except (OSError, ValueError):
            return None
        file = record.get("file")
        if folder.is_symlink() or not isinstance(file, str) or not _scene_name(file):
            return None
        path = folder / file
        if not _plain_file(path) or not os.path.realpath(path).startswith(os.path.realpath(folder) + os.sep):
            return None
        return path, record["info"]

    def commit(self, upload_id: str, staging: Path, scene_file: Path, info: dict) -> bool:
        """Move a validated upload into place; False when the same file was already there."""
        try:
            write_json_atomically(staging / "info.json", {"file": scene_file.relative_to(staging).as_posix(), "info": info})
            os.rename(staging, self.root / upload_id)
        except OSError as error:
            remove_tree(staging)
            if error.errno in (errno.EEXIST, errno.ENOTEMPTY):
                return False
            if error.errno == errno.ENOSPC:
                raise no_space_error(error, "the upload") from None
            raise
        return True

    def list(self) -> list[tuple[str, Path, dict]]:
        found = []
        for folder in sorted(self.root.iterdir()):
            record = self.find(folder.name)
            if record is not None:
                found.append((folder.name, *record))
        return found

    def delete(self, upload_id: str) -> Path:
        record = self.find(upload_id)
        if record is None:
            raise ApiError(404, f"no uploaded scene {upload_id}")
        doomed = self.root / f"{STAGING_PREFIX}deleted-{upload_id}-{secrets.token_hex(4)}"
        try:
            os.rename(self.root / upload_id, doomed)
        except FileNotFoundError:
            raise ApiError(404, f"no uploaded scene {upload_id}") from None
        remove_tree(doomed)
        return record[0]


def upload_name(filename: str) -> str:
    """The base name of an upload's file as sent, for display only: its last part after `/` or `\\`,
    without control characters, at most MAX_NAME_LENGTH characters."""
    base = re.split(r"[/\\]", filename)[-1]
    return "".join(ch for ch in base if ch.isprintable())[:MAX_NAME_LENGTH]


def _scene_name(name: str) -> bool:
    """A stored record's scene file: scene.<ext>, or a relative name under files/ without `..`."""
    path = PurePosixPath(name)
    if path.suffix.lower() not in SCENE_EXTENSIONS:
        return False
    if len(path.parts) == 1:
        return path.stem == "scene"
    return path.parts[0] == UNPACKED_FOLDER and not path.is_absolute() and ".." not in path.parts


def _bad_archive(detail: str) -> ApiError:
    return ApiError(400, f"the archive {detail}", code="bad_request")


def _checked_members(archive: zipfile.ZipFile, total_limit: int) -> list[str]:
    """The archive's file names, once every entry is known safe to unpack (see UploadStore.unpack)."""
    entries = archive.infolist()
    if len(entries) > MAX_ARCHIVE_ENTRIES:
        raise ApiError(413, f"the archive has {len(entries)} entries, over the limit of {MAX_ARCHIVE_ENTRIES}")
    seen: dict[str, str] = {}
    files: list[str] = []
    total = 0
    for info in entries:
        name = info.filename
        parts = PurePosixPath(name).parts
        if (not name or name.startswith("/") or "\\" in name or "\0" in name or (len(name) > 1 and name[1] == ":")
                or any(part in ("..", ".") for part in parts)):
            raise _bad_archive(f"entry {name!r} is not a plain relative name")
        mode = info.external_attr >> 16
        if stat.S_ISLNK(mode) or (stat.S_IFMT(mode) and not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))):
            raise _bad_archive(f"entry {name!r} is a link or special file; only files and folders are unpacked")
        if info.flag_bits & 0x1:
            raise _bad_archive(f"entry {name!r} is encrypted")
        key = name.rstrip("/").casefold()
        if key in seen:
            same = seen[key] == name
            raise _bad_archive(f"entry {name!r} {'appears twice' if same else 'differs only in case from ' + repr(seen[key])}")
        seen[key] = name
        if info.is_dir():
            continue
        total += info.file_size
        if total > total_limit:
            raise ApiError(413, f"the archive unpacks to more than the limit of {total_limit} bytes")
        if info.file_size > COPY_CHUNK and info.file_size > MAX_RATIO * max(info.compress_size, 1):
            raise ApiError(413, f"entry {name!r} unpacks to over {MAX_RATIO} times its compressed size")
        files.append(name)
    folders = {str(parent).casefold() for name in files for parent in PurePosixPath(name).parents}
    for name in files:
        if name.casefold() in folders:
            raise _bad_archive(f"entry {name!r} is both a file and a folder")
    return files


def _root_layer(files: list[str], root: str | None) -> str:
    if root is not None:
        if root not in files or PurePosixPath(root).suffix.lower() not in SCENE_EXTENSIONS:
            raise ApiError(400, f"root {root!r} is not a USD layer in the archive", code="bad_request")
        return root
    tops = {PurePosixPath(name).parts[0] for name in files}
    depth = 1 if len(tops) == 1 and not any("/" not in name for name in files) else 0
    layers = [name for name in files if len(PurePosixPath(name).parts) == depth + 1
              and PurePosixPath(name).suffix.lower() in SCENE_EXTENSIONS]
    if len(layers) != 1:
        found = ", ".join(layers) if layers else "none"
        raise ApiError(400, f"the archive must have one USD layer at its top, or the field root naming one (found {found})",
                       code="bad_request")
    return layers[0]


def _extract(archive: zipfile.ZipFile, info: zipfile.ZipInfo, folder: Path) -> None:
    """One checked entry, never more bytes than its header declares."""
    target = folder / info.filename
    if info.is_dir():
        target.mkdir(parents=True, exist_ok=True)
        return
    target.parent.mkdir(parents=True, exist_ok=True)
    written = 0
    with archive.open(info) as source, open(target, "xb") as out:
        while chunk := source.read(COPY_CHUNK):
            written += len(chunk)
            if written > info.file_size:
                raise _bad_archive(f"entry {info.filename!r} is larger than its header says")
            out.write(chunk)


# ---- streamed zips -------------------------------------------------------------------------------

ZIP_CHUNK = 1024 * 1024


class _Chunks:
    """A write-only file for zipfile whose bytes are taken out as they are written (no seek: zipfile
    then writes data descriptors after each entry)."""

    def __init__(self):
        self.pending = bytearray()

    def write(self, data) -> int:
        self.pending += data
        return len(data)

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass

    def take(self) -> bytes:
        data, self.pending = bytes(self.pending), bytearray()
        return data


def zip_stream(folder: Path, names: list[str]):
    chunks = _Chunks()
    with zipfile.ZipFile(chunks, "w", compression=zipfile.ZIP_STORED) as archive:
        for name in names:
            with open(folder / name, "rb") as source, archive.open(name, "w") as entry:
                while block := source.read(ZIP_CHUNK):
                    entry.write(block)
                    yield chunks.take()
            yield chunks.take()
    yield chunks.take()
