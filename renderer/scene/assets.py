"""Asset paths: resolving them, confining them to the scene's folder, checking texture headers."""

from __future__ import annotations

import os

import OpenImageIO as oiio
from pxr import Ar, Usd

from ..errors import InvalidScene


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
        raise InvalidScene(f"{what} {path} is outside the scene folder {os.path.realpath(root)}")


def asset_attribute_path(attr: Usd.Attribute, time=Usd.TimeCode.Default()) -> str | None:
    """Absolute path of an asset-valued attribute: USD's resolved path, or, for a file that does not
    exist, the authored path anchored to the layer that authored it."""
    value = attr.Get(time)
    if value is None or not value.path:
        return None
    if value.resolvedPath:
        return value.resolvedPath
    stack = attr.GetPropertyStack(time)
    if stack and not os.path.isabs(value.path):
        return stack[0].layer.ComputeAbsolutePath(value.path)
    return value.path


class TextureCatalog:
    """Every texture file a scene uses, checked once: inside the scene folder, present, and with a
    header no larger than `max_size` texels a side (read without decoding pixels)."""

    def __init__(self, asset_root: str | None, max_size: int, problems: list[str]):
        self.asset_root = asset_root
        self.max_size = max_size
        self.problems = problems
        self._usable: dict[str, bool] = {}

    def check(self, path: str, where: str) -> bool:
        """Refuse an escaping or oversized texture (InvalidScene); False for an unreadable one."""
        if path in self._usable:
            return self._usable[path]
        confine(path, self.asset_root, f"texture of {where}")
        usable = False
        if "<UDIM>" in path:
            self.problems.append(f"{where}: UDIM texture {path} is not supported; rendered without it")
        elif not os.path.isfile(outer_file(path)):
            self.problems.append(f"{where}: texture {path} not found; rendered without it")
        else:
            image = oiio.ImageInput.open(path)
            if image is None:
                self.problems.append(f"{where}: texture {path} is unreadable ({oiio.geterror()}); rendered without it")
            else:
                spec = image.spec()
                image.close()
                if max(spec.width, spec.height) > self.max_size:
                    raise InvalidScene(
                        f"texture {path} is {spec.width}x{spec.height}, over the limit of {self.max_size} texels a side"
                    )
                usable = True
        self._usable[path] = usable
        return usable
