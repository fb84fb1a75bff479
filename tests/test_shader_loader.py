"""Shader loader: a compile error names the file and line it came from, in the stage it is in."""

from __future__ import annotations

import pytest

from renderer.gl import shaders
from renderer.gl.shaders import ShaderError, load_program

pytestmark = pytest.mark.gl


def test_a_fragment_error_names_the_included_file_and_line(engine, tmp_path, monkeypatch):
    (tmp_path / "ok.vert").write_text('#include "helpers.glsl"\nvoid main() { gl_Position = vec4(halve(1.0)); }\n')
    (tmp_path / "helpers.glsl").write_text("float halve(float x) { return 0.5 * x; }\n")
    (tmp_path / "broken.frag").write_text('#include "helpers.glsl"\nout vec4 c;\n\nvoid main() { c = vec4(nope); }\n')
    monkeypatch.setattr(shaders, "SHADER_DIR", tmp_path)
    with pytest.raises(ShaderError) as error:
        load_program(engine.ctx, "ok.vert", "broken.frag")
    assert "broken.frag:4: error: `nope' undeclared" in str(error.value)
