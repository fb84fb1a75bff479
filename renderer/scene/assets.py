"""Asset paths: resolving them, confining them to the scene's folder, checking texture headers."""

from __future__ import annotations

import os
import shutil
import tempfile
import weakref
import zipfile

import OpenImageIO as oiio
from pxr import Ar, Sdf, Usd

from ..errors import InvalidScene
from .types import Warnings


def outer_file(path: str) -> str:
    """The file on disk behind a path, package-relative paths included ("a.usdz[tex.png]" -> "a.usdz")."""
    return Ar.SplitPackageRelativePathOuter(path)[0] if path.endswith("]") else path


def inside(path: str, root: str) -> bool:
    """True when `path`, symlinks and `..` resolved, lies inside the folder `root`."""
    real = os.path.realpath(outer_file(path))
    real_root = os.path.realpath(root)
    return os.path.commonpath([real, real_root]) == real_root


def confine(path: str, root: str | None, what: str) -> None:
    if root is not None and not inside(path, root):
        raise InvalidScene(f"{what} {path} is outside the scene folder", problems=[f"{path}: outside the scene folder"])


def anchored(layer: Sdf.Layer, written: str) -> str:
    """The absolute path of an asset path as written in `layer`. USD leaves a bare name it cannot
    find ("tex.png") as it is; it is then the one beside the layer, never one in the working directory."""
    path = layer.ComputeAbsolutePath(written)
    if os.path.isabs(outer_file(path)):
        return path
    return os.path.join(os.path.dirname(outer_file(layer.realPath or layer.identifier)), path)


def authored_assets(attr: Usd.Attribute, time=Usd.TimeCode.Default()) -> list[tuple[str, str, str]]:
    """(absolute path, path as written, identifier of the layer that wrote it) of each path in an asset
    or asset[] attribute's value: USD's resolved path, or, for a file that does not exist, the authored
    path anchored to the layer that authored it."""
    value = attr.Get(time)
    assets = [value] if isinstance(value, Sdf.AssetPath) else list(value or [])
    stack = attr.GetPropertyStack(time)
    layer = stack[0].layer if stack else None
    found = []
    for asset in assets:
        source = layer.identifier if layer is not None else ""
        if asset.resolvedPath:
            found.append((asset.resolvedPath, asset.path, source))
        elif asset.path:
            absolute = anchored(layer, asset.path) if layer is not None and not os.path.isabs(asset.path) else asset.path
            found.append((absolute, asset.path, source))
    return found


def asset_paths(attr: Usd.Attribute, time=Usd.TimeCode.Default()) -> list[str]:
    """Absolute paths of an asset or asset[] attribute's value (see authored_assets)."""
    return [path for path, _, _ in authored_assets(attr, time)]


def asset_attribute_path(attr: Usd.Attribute, time=Usd.TimeCode.Default()) -> str | None:
    """The absolute path of an asset-valued attribute (see asset_paths), None when empty."""
    paths = asset_paths(attr, time)
    return paths[0] if paths else None


class TextureCatalog:
    """Every texture file a scene uses, checked once: inside the scene folder, present, and with a
    header no larger than `max_size` texels a side (read without decoding pixels). A texture inside
    a .usdz package is copied out to a folder that lives as long as the catalog."""

    def __init__(self, asset_root: str | None, max_size: int, warnings: Warnings):
        self.asset_root = asset_root
        self.max_size = max_size
        self.warnings = warnings
        self._readable: dict[str, str | None] = {}
        self._extracted: str | None = None

    def check(self, path: str, where: str) -> str | None:
        """The file to read for texture `path` of the prim `where`, or None (a warning added) when it cannot be read.
        InvalidScene for a texture outside the scene folder or over the size limit."""
        if path not in self._readable:
            confine(path, self.asset_root, f"texture of {where}")
            self._readable[path] = self._readable_file(path, where)
        return self._readable[path]

    def _readable_file(self, path: str, where: str) -> str | None:
        if "<UDIM>" in path:
            self.warnings.add(where, "texture", f"UDIM texture {path} is not supported; rendered without it")
            return None
        if not os.path.isfile(outer_file(path)):
            self.warnings.add(where, "asset", f"texture {path} not found; rendered without it")
            return None
        file = self._extract(path, where) if path != outer_file(path) else path
        if file is None:
            return None
        image = oiio.ImageInput.open(file)
        if image is None:
            reason = " ".join(oiio.geterror().split())  # the reader's message may span lines
            self.warnings.add(where, "texture", f"texture {path} is unreadable ({reason}); rendered without it")
            return None
        spec = image.spec()
        image.close()
        if max(spec.width, spec.height) > self.max_size:
            raise InvalidScene(f"texture {path} is {spec.width}x{spec.height}, over the limit of {self.max_size} texels a side",
                               problems=[f"{where}: texture {path} is {spec.width}x{spec.height} texels"])
        return file

    def _extract(self, path: str, where: str) -> str | None:
        """Copy "pkg.usdz[inner/tex.png]" out of its package. USDZ members are stored uncompressed,
        so a member is never larger than the package; compressed or nested members are refused."""
        package, member = Ar.SplitPackageRelativePathOuter(path)
        try:
            return self._copy_member(package, member, path, where)
        except (zipfile.BadZipFile, OSError) as error:
            self.warnings.add(where, "texture", f"texture {path} cannot be read from its package ({error}); rendered without it")
            return None

    def _copy_member(self, package: str, member: str, path: str, where: str) -> str | None:
        with zipfile.ZipFile(package) as archive:
            try:
                info = archive.getinfo(member)
            except KeyError:
                info = None
            if info is None or info.compress_type != zipfile.ZIP_STORED:
                why = "not in the package" if info is None else "compressed, which USDZ does not allow"
                self.warnings.add(where, "texture", f"texture {path} is {why}; rendered without it")
                return None
            if self._extracted is None:
                self._extracted = tempfile.mkdtemp(prefix="usdz-textures-")
                weakref.finalize(self, shutil.rmtree, self._extracted, ignore_errors=True)
            target = os.path.join(self._extracted, f"{len(os.listdir(self._extracted))}{os.path.splitext(member)[1]}")
            with archive.open(info) as source, open(target, "wb") as copy:
                shutil.copyfileobj(source, copy)
        return target
