"""The headless EGL OpenGL context and the few raw GL entry points moderngl does not wrap.

One context has one owner thread (the RenderEngine's). moderngl's garbage collection is set to
`context_gc`, so GL objects are only released when the owner calls `ctx.gc()`.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from typing import Any

import moderngl
import threadpoolctl

from ..errors import RenderError

GL_NO_ERROR = 0
GL_FRAMEBUFFER = 0x8D40
GL_COLOR_ATTACHMENT0 = 0x8CE0
GL_DEPTH_ATTACHMENT = 0x8D00
GL_FRAMEBUFFER_COMPLETE = 0x8CD5
GL_TEXTURE_CUBE_MAP_SEAMLESS = 0x884F
GL_TEXTURE_CUBE_MAP = 0x8513
GL_TEXTURE_CUBE_MAP_POSITIVE_X = 0x8515

REQUIRED_GL_VERSION = 430
# gl_Layer from the vertex shader (instanced capture, cube fills) and gl_BaseInstanceARB (a capture
# run's face mask in layered captures)
REQUIRED_EXTENSIONS = ("GL_ARB_shader_viewport_layer_array", "GL_ARB_shader_draw_parameters")
GL_OBJECT_KINDS = ("Buffer", "Texture", "Framebuffer", "Renderbuffer", "VertexArray", "Program", "Shader", "Query", "Sampler")


class GLFailure(RenderError):
    """The driver reported an error; the message names the pass that caused it."""

    category = "gl"


def create_gl_context(device_index: int | None = None) -> moderngl.Context:
    """An OpenGL 4.3+ core context through EGL, with no window or X server.

    `device_index` picks an EGL device on machines with several GPUs (None: the platform default,
    which honours GLCONTEXT_DEVICE_INDEX). Mesa needs EGL_PLATFORM=surfaceless, set here if unset.
    """
    os.environ.setdefault("EGL_PLATFORM", "surfaceless")
    leave_cores_to_gl()
    kwargs: dict[str, Any] = {"standalone": True, "backend": "egl", "require": REQUIRED_GL_VERSION}
    if device_index is not None:
        kwargs["device_index"] = int(device_index)
    try:
        ctx = moderngl.create_context(**kwargs)
    except Exception as exc:  # the driver's own message is the useful part
        raise GLFailure(f"cannot create an EGL OpenGL {REQUIRED_GL_VERSION // 100}.{REQUIRED_GL_VERSION % 100 // 10} context: {exc}") from exc
    missing = [name for name in REQUIRED_EXTENSIONS if name not in ctx.extensions]
    if missing:
        renderer = ctx.info.get("GL_RENDERER", "unknown")
        ctx.release()
        raise GLFailure(f"the OpenGL driver ({renderer}) lacks {', '.join(missing)}")
    ctx.gc_mode = "context_gc"
    raw = RawGL.get()
    raw.glEnable(GL_TEXTURE_CUBE_MAP_SEAMLESS)
    return ctx


def leave_cores_to_gl() -> None:
    """One BLAS thread for this process. numpy's OpenBLAS workers busy-wait for a while after each
    call, and on a CPU driver (llvmpipe) they take the cores its rasteriser threads draw on: a 512²
    capture of the stress probe measured 99 ms with two BLAS threads and 62 ms with one. The
    renderer's matrices have at most a few thousand rows, so one thread is enough for them."""
    threadpoolctl.threadpool_limits(limits=1, user_api="blas")


# glFlush after about this many submitted triangles. llvmpipe rasterises what was submitted up to a
# flush (or a framebuffer change) on its threads while the submitting thread goes on binning; a
# pass that never changes framebuffer (a layered capture, a frame) otherwise rasterises nothing
# before its last draw is binned. Measured on the stress probe at 512^2: gs 82 -> 56 ms,
# instanced 65 -> 48 ms.
FLUSH_TRIANGLES = 16384


class Submission:
    """Counts the triangles a pass submits and flushes every FLUSH_TRIANGLES of them."""

    def __init__(self, every: int = FLUSH_TRIANGLES):
        self.every = every
        self.pending = 0

    def submitted(self, triangles: int) -> None:
        self.pending += triangles
        if self.pending >= self.every:
            RawGL.get().glFlush()
            self.pending = 0


class RawGL:
    """ctypes bindings, resolved through eglGetProcAddress, for layered framebuffer attachment and
    texture-to-texture copies."""

    _instance: RawGL | None = None

    @classmethod
    def get(cls) -> RawGL:
        if cls._instance is None:
            cls._instance = cls()
        return cls._instance

    def __init__(self):
        egl = ctypes.CDLL(ctypes.util.find_library("EGL") or "libEGL.so.1")
        egl.eglGetProcAddress.restype = ctypes.c_void_p
        egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]

        def bind(name: str, restype, *argtypes):
            address = egl.eglGetProcAddress(name.encode())
            if not address:
                raise GLFailure(f"the GL driver has no {name}")
            return ctypes.CFUNCTYPE(restype, *argtypes)(address)

        u = ctypes.c_uint
        self.glGenFramebuffers = bind("glGenFramebuffers", None, ctypes.c_int, ctypes.POINTER(u))
        self.glDeleteFramebuffers = bind("glDeleteFramebuffers", None, ctypes.c_int, ctypes.POINTER(u))
        self.glBindFramebuffer = bind("glBindFramebuffer", None, u, u)
        self.glFramebufferTexture = bind("glFramebufferTexture", None, u, u, u, ctypes.c_int)
        self.glFramebufferTextureLayer = bind("glFramebufferTextureLayer", None, u, u, u, ctypes.c_int, ctypes.c_int)
        self.glCheckFramebufferStatus = bind("glCheckFramebufferStatus", u, u)
        self.glEnable = bind("glEnable", None, u)
        self.glDisable = bind("glDisable", None, u)
        self.glGetError = bind("glGetError", u)
        self.glFlush = bind("glFlush", None)
        self.glGetIntegerv = bind("glGetIntegerv", None, u, ctypes.POINTER(ctypes.c_int))
        self.glProgramUniform1iv = bind("glProgramUniform1iv", None, u, ctypes.c_int, ctypes.c_int,
                                        ctypes.POINTER(ctypes.c_int))
        self.glCopyImageSubData = bind("glCopyImageSubData", None, u, u, ctypes.c_int, ctypes.c_int, ctypes.c_int,
                                       ctypes.c_int, u, u, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int,
                                       ctypes.c_int, ctypes.c_int, ctypes.c_int)
        self.object_queries = {kind: bind(f"glIs{kind}", ctypes.c_ubyte, u) for kind in GL_OBJECT_KINDS}

    def gen_framebuffer(self) -> int:
        fbo = ctypes.c_uint(0)
        self.glGenFramebuffers(1, ctypes.byref(fbo))
        return fbo.value

    def copy_cube_level(self, source: int, source_level: int, destination: int, destination_level: int,
                        side: int) -> None:
        """Copy mip `source_level` of the cube texture `source` (all six faces, `side` texels a
        side) into mip `destination_level` of `destination`, texel for texel (same format)."""
        self.glCopyImageSubData(source, GL_TEXTURE_CUBE_MAP, source_level, 0, 0, 0,
                                destination, GL_TEXTURE_CUBE_MAP, destination_level, 0, 0, 0, side, side, 6)

    def delete_framebuffer(self, fbo: int) -> None:
        handle = ctypes.c_uint(fbo)
        self.glDeleteFramebuffers(1, ctypes.byref(handle))


def check_gl(ctx: moderngl.Context, pass_name: str) -> None:
    """Raise GLFailure naming `pass_name` if the driver has an error pending."""
    error = ctx.error
    if error != "GL_NO_ERROR":
        raise GLFailure(f"OpenGL error {error} in pass '{pass_name}'")


def collect_garbage(ctx: moderngl.Context) -> int:
    """Release the GL objects whose Python wrappers were collected (gc_mode "context_gc").
    A wrapper released explicitly leaves an InvalidObject placeholder in moderngl's queue, which
    has nothing to release and is dropped here."""
    pending = ctx.objects
    releasable = [obj for obj in pending if hasattr(obj, "release")]
    pending.clear()
    pending.extend(releasable)
    return ctx.gc()


def count_live_gl_objects(max_name: int = 1 << 16) -> dict[str, int]:
    """Names the driver reports as live objects, per kind (glIsBuffer, glIsTexture, ...), scanning
    names upward until 256 consecutive names are unused by every kind. Needs a current context."""
    raw = RawGL.get()
    counts = {kind: 0 for kind in GL_OBJECT_KINDS}
    misses = 0
    for name in range(1, max_name):
        hit = False
        for kind, query in raw.object_queries.items():
            if query(name):
                counts[kind] += 1
                hit = True
        misses = 0 if hit else misses + 1
        if misses >= 256:
            break
    return counts
