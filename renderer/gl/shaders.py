"""Shader files: `renderer/shaders/<domain>_<name>.<stage>` with `#include "file.glsl"`, injected
`#define`s (the shared constants of constants.py in every program, then the program's own) and
`#line` directives, so a compile error names the file and line it came from.

Each expanded file is given a source-string number; `#line L N` resets the driver's counter, and
compile logs ("0:12(3): error" or "ERROR: 3:12") are rewritten back to "file.glsl:12".
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from importlib import resources

import moderngl

from ..errors import RenderError
from .constants import shader_defines

SHADER_DIR = resources.files("renderer") / "shaders"  # renderer/shaders/, shipped inside the package
GLSL_VERSION = "#version 430 core"
_INCLUDE = re.compile(r'^\s*#include\s+"([^"]+)"\s*$')
_LOG_LOCATION = re.compile(r"(?:(\d+):(\d+)\(\d+\)|ERROR:\s*(\d+):(\d+))")


class ShaderError(RenderError):
    category = "gl"


class ShaderSource:
    """One stage's expanded source and the file table that maps source numbers back to names."""

    def __init__(self, path: str, defines: Mapping[str, object], extensions: tuple[str, ...] = ()):
        self.files: list[str] = []
        body = self._expand(path, stack=())
        header = [GLSL_VERSION]
        header += [f"#extension {name} : require" for name in extensions]
        header += [f"#define {key} {_define_value(value)}" for key, value in sorted(defines.items())]
        self.text = "\n".join(header) + "\n" + body

    def _expand(self, name: str, stack: tuple[str, ...]) -> str:
        if name in stack:
            raise ShaderError(f"shader include cycle: {' -> '.join(stack + (name,))}")
        path = SHADER_DIR / name
        if not path.is_file():
            where = f" (included from {stack[-1]})" if stack else ""
            raise ShaderError(f"shader file not found: {name}{where}")
        number = len(self.files)
        self.files.append(name)
        out = [f"#line 1 {number}"]
        for line_no, line in enumerate(path.read_text().splitlines(), start=1):
            match = _INCLUDE.match(line)
            if match:
                out.append(self._expand(match.group(1), stack + (name,)))
                out.append(f"#line {line_no + 1} {number}")
            else:
                out.append(line)
        return "\n".join(out)

    def explain(self, log: str) -> str:
        """The driver's log with source numbers replaced by file names."""

        def name(match: re.Match) -> str:
            number, line = (match.group(1), match.group(2)) if match.group(1) else (match.group(3), match.group(4))
            index = int(number)
            file = self.files[index] if index < len(self.files) else f"source {index}"
            return f"{file}:{line}"

        return _LOG_LOCATION.sub(name, log)


_STAGE_HEADING = re.compile(r"^(vertex_shader|fragment_shader|geometry_shader)\n=+\n", re.MULTILINE)


def explain_log(message: str, sources: dict[str, ShaderSource]) -> str:
    """moderngl's log with each stage's section ("fragment_shader\n====") explained by that stage's
    own file table; text outside a stage's section (a link log) by the first stage's."""
    parts = _STAGE_HEADING.split(message)  # [before, stage, body, stage, body, ...]
    first = next(iter(sources.values()))
    out = [first.explain(parts[0])]
    for stage, body in zip(parts[1::2], parts[2::2]):
        out.append(f"{stage}\n{'=' * len(stage)}\n" + sources.get(stage, first).explain(body))
    return "".join(out)


def _define_value(value) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    return str(int(value)) if isinstance(value, int) else str(value)  # an IntEnum as its number


def with_shared(defines: Mapping[str, object] | None) -> dict[str, object]:
    """A program's own defines after every shared constant; redefining one is an error."""
    shared = shader_defines()
    clash = sorted(shared.keys() & (defines or {}).keys())
    if clash:
        raise ShaderError(f"program defines redefine shared constants: {', '.join(clash)}")
    return {**shared, **(defines or {})}


def load_program(ctx: moderngl.Context, vertex: str, fragment: str | None = None, geometry: str | None = None,
                 defines: Mapping[str, object] | None = None, extensions: tuple[str, ...] = ()) -> moderngl.Program:
    """Compile and link a program from shader files, with every shared constant defined; errors
    name the file and line."""
    defines = with_shared(defines)
    stages = {"vertex_shader": vertex, "fragment_shader": fragment, "geometry_shader": geometry}
    sources = {key: ShaderSource(path, defines, extensions) for key, path in stages.items() if path}
    try:
        texts = {key: source.text for key, source in sources.items()}
        return ctx.program(vertex_shader=texts["vertex_shader"], fragment_shader=texts.get("fragment_shader"),
                           geometry_shader=texts.get("geometry_shader"))
    except moderngl.Error as exc:
        message = explain_log(str(exc), sources)
        files = ", ".join(path for path in stages.values() if path)
        first_line = next((line for line in message.splitlines() if "error" in line.lower()), message.strip())
        raise ShaderError(f"shader program ({files}) failed: {first_line.strip()}", problems=message.splitlines()) from exc


def load_compute(ctx: moderngl.Context, path: str, defines: Mapping[str, object] | None = None) -> moderngl.ComputeShader:
    """Compile a compute shader from a shader file, with every shared constant defined; errors
    name the file and line."""
    source = ShaderSource(path, with_shared(defines))
    try:
        return ctx.compute_shader(source.text)
    except moderngl.Error as exc:
        message = source.explain(str(exc))
        first_line = next((line for line in message.splitlines() if "error" in line.lower()), message.strip())
        raise ShaderError(f"compute shader ({path}) failed: {first_line.strip()}", problems=message.splitlines()) from exc
