"""Uniform setters: values written only when they change, arrays padded to their declared length,
numpy matrices as GL's column-major values, sampler arrays bound to texture units."""

from __future__ import annotations

import ctypes

import moderngl
import numpy as np

from .context import RawGL


def write_uniform(program: moderngl.Program, name: str, uniform: moderngl.Uniform, value) -> None:
    """Write a uniform unless it already holds `value` (the last value written is kept per
    program in program.extra: many draws in a row share materials, lights and probes)."""
    if program.extra is None:
        program.extra = {}
    if program.extra.get(name) != value:
        uniform.value = value
        program.extra[name] = value


def _uniform(program: moderngl.Program, name: str) -> moderngl.Uniform | None:
    """The uniform `name` if the compiled program still has it (unused uniforms are optimised away)."""
    member = program.get(name, None)  # a dict lookup; `name in program` walks every member
    return member if isinstance(member, moderngl.Uniform) else None


def uniform(program: moderngl.Program, name: str) -> moderngl.Uniform:
    """The uniform `name` of a program that must have it (KeyError when the compiler removed it)."""
    member = program[name]
    if not isinstance(member, moderngl.Uniform):
        raise TypeError(f"{name} is not a uniform")
    return member


def set_uniform(program: moderngl.Program, name: str, value) -> None:
    """Set a uniform if the compiled program still has it (unused uniforms are optimised away)."""
    uniform = _uniform(program, name)
    if uniform is not None:
        write_uniform(program, name, uniform, value)


def gl_matrix(matrix: np.ndarray) -> tuple:
    """A numpy matrix (column-vector convention) as GL's column-major uniform value."""
    return tuple(np.asarray(matrix, np.float32).T.ravel())


def set_uniform_array(program: moderngl.Program, name: str, values: list, length: int, fill) -> None:
    """Set a uniform array padded to `length`; the driver may report a shorter array when the
    shader only reads its first elements, and then only those are set."""
    uniform = _uniform(program, name)
    if uniform is not None:
        active = min(length, uniform.array_length)
        padded = list(values) + [fill] * (length - len(values))
        write_uniform(program, name, uniform, padded[:active] if active > 1 else padded[0])


def set_sampler_units(program: moderngl.Program, name: str, units: list[int]) -> None:
    """Point a sampler array uniform at texture units with glProgramUniform1iv: moderngl 5 leaves
    samplerCubeShadow uniforms unset when written through `.value`."""
    uniform = _uniform(program, name)
    if uniform is not None:
        count = min(len(units), uniform.array_length)
        values = (ctypes.c_int * count)(*units[:count])
        RawGL.get().glProgramUniform1iv(program.glo, uniform.location, count, values)
