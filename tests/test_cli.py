"""The command line: bad inputs end in exit code 2 and one line naming the problem; good ones work."""

from __future__ import annotations

import argparse
import fcntl
import json
import os
import pty
import re
import struct
import subprocess
import sys
import termios
from pathlib import Path

import pytest

from renderer.encode import read_image

REPO = Path(__file__).resolve().parents[1]
SHOWCASE = REPO / "service" / "bundled_scenes" / "reflections_showcase.usda"
ROOM = REPO / "service" / "bundled_scenes" / "mirror_room.usda"


def run_cli(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    env = dict(os.environ, EGL_PLATFORM="surfaceless")
    return subprocess.run([sys.executable, "-m", "renderer", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=REPO, env=env)


def assert_one_line_error(result: subprocess.CompletedProcess, *words: str) -> None:
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, f"expected one line, got: {result.stderr!r}"
    assert "Traceback" not in result.stderr
    for word in words:
        assert word.lower() in lines[0].lower(), lines[0]


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bad")
    (folder / "not_usd.usda").write_text("this is not a USD layer\n{[(\n")
    crate = (REPO / "service" / "bundled_scenes" / "assets" / "stress_assets.usdc").read_bytes()
    (folder / "truncated.usdc").write_bytes(crate[: len(crate) // 3])
    text = ROOM.read_text()
    (folder / "truncated.usda").write_text(text[: len(text) // 2])
    return folder


@pytest.mark.parametrize("args, words", [
    (("render", "/no/such/scene.usda", "--out", "OUT.png"), ("not found", "/no/such/scene.usda")),
    (("render", str(ROOM), "--width", "0", "--out", "OUT.png"), ("width",)),
    (("render", str(ROOM), "--width", "100000", "--out", "OUT.png"), ("width",)),
    (("render", str(ROOM), "--time", "nan", "--out", "OUT.png"), ("time", "finite")),
    (("render", str(ROOM), "--time", "inf", "--out", "OUT.png"), ("time", "finite")),
    (("render", str(ROOM), "--camera", "/World/NoSuchCamera", "--out", "OUT.png"), ("/World/NoSuchCamera",)),
    (("render", str(ROOM), "--reflections", "shiny", "--out", "OUT.png"), ("reflections",)),
    (("render", str(ROOM), "--bounces", "9", "--out", "OUT.png"), ("bounces",)),
    (("render", str(ROOM), "--out", "OUT.jpg"), (".png or .exr",)),
    (("bake", str(ROOM), "--probe", "/World/Nope", "--out", "OUTDIR"), ("/World/Nope",)),
    (("bake", str(ROOM), "--position", "1,2", "--out", "OUTDIR"), ("position",)),
    (("bake", str(ROOM), "--layout", "latlong", "--format", "png", "--probe", "/World/RoomProbe", "--out", "OUTDIR"), ("EXR only",)),
    (("info", "/no/such.usda"), ("not found",)),
    (("info", str(ROOM), "--purposes", "default,hidden"), ("purposes", "hidden")),
    (("render", str(ROOM), "--purposes", "", "--out", "OUT.png"), ("purposes",)),
    (("render", str(ROOM), "--height", "10000", "--out", "OUT.png"), ("17778×10000", "larger than the limit")),
    (("frobnicate",), ("invalid choice",)),
])
def test_bad_arguments_exit_2_with_one_line(args, words, tmp_path):
    args = tuple(str(tmp_path / a) if a in ("OUT.png", "OUT.jpg", "OUTDIR") else a for a in args)
    assert_one_line_error(run_cli(*args), *words)


@pytest.mark.parametrize("name, words", [("not_usd.usda", ("not_usd.usda",)), ("truncated.usdc", ("truncated.usdc",)),
                                         ("truncated.usda", ("truncated.usda",))])
def test_unreadable_usd_exits_2_naming_the_file(bad_files, name, words, tmp_path):
    assert_one_line_error(run_cli("render", str(bad_files / name), "--out", str(tmp_path / "x.png")), *words)


def test_time_outside_the_range_renders_held_values_and_says_so(tmp_path):
    stats_path = tmp_path / "stats.json"
    result = run_cli("render", str(SHOWCASE), "--time", "1000", "--width", "96", "--height", "54", "--reflections", "sky",
                     "--out", str(tmp_path / "held.exr"), "--stats", str(stats_path))
    assert result.returncode == 0, result.stderr
    stats = json.loads(stats_path.read_text())
    assert stats["time_held"] is True and stats["time"] == 1000.0
    image, attributes = read_image(tmp_path / "held.exr")
    assert image.shape == (54, 96, 4)


def test_render_writes_png_and_stats_with_every_phase(tmp_path):
    stats_path = tmp_path / "stats.json"
    result = run_cli("render", str(ROOM), "--width", "128", "--height", "72", "--probe-size", "32", "--strategy", "gs",
                     "--repeat", "2", "--out", str(tmp_path / "room.png"), "--stats", str(stats_path))
    assert result.returncode == 0, result.stderr
    stats = json.loads(stats_path.read_text())
    assert set(stats["phases_ms"]) >= {"load", "animate", "capture", "shade", "readback", "encode"}
    assert stats["strategy"] == "gs" and stats["repeat"] == 2 and "llvmpipe" in stats["gl_renderer"] or stats["gl_renderer"]
    assert stats["captured_faces"]["/World/RoomProbe"] == ["px", "nx", "py", "ny", "pz", "nz"]
    image, _ = read_image(tmp_path / "room.png")
    assert image.shape[:2] == (72, 128)


def test_sequence_writes_one_file_per_time_code(tmp_path):
    stats_path = tmp_path / "stats.json"
    result = run_cli("render", str(SHOWCASE), "--time", "0:2:1", "--width", "64", "--height", "36", "--probe-size", "16",
                     "--out", str(tmp_path / "seq" / "frame_%04d.exr"), "--stats", str(stats_path))
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in (tmp_path / "seq").iterdir()) == ["frame_0000.exr", "frame_0001.exr", "frame_0002.exr"]
    stats = json.loads(stats_path.read_text())
    assert [s["time"] for s in stats] == [0.0, 1.0, 2.0]


def run_cli_on_terminal(*args: str, timeout: float = 240) -> tuple[int, str]:
    """Run the CLI with a pseudo-terminal of 24 x 100 as its stderr: (exit code, what it wrote there)."""
    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    try:
        process = subprocess.Popen([sys.executable, "-m", "renderer", *args], stdout=subprocess.DEVNULL, stderr=follower,
                                   cwd=REPO, env=dict(os.environ, EGL_PLATFORM="surfaceless"))
        os.close(follower)
        written = bytearray()
        while True:
            try:
                chunk = os.read(leader, 4096)
            except OSError:  # EIO: the process closed its end
                break
            if not chunk:
                break
            written += chunk
        return process.wait(timeout=timeout), written.decode()
    finally:
        os.close(leader)


SEQUENCE = ("render", str(SHOWCASE), "--time", "0:2:1", "--width", "32", "--height", "18", "--probe-size", "8")
FRAME_LINE = re.compile(r"^frame (\d+): time (\d+): \d+\.\d ms$")


def test_a_sequence_shows_a_progress_bar_on_a_terminal_only(tmp_path):
    code, written = run_cli_on_terminal(*SEQUENCE, "--out", str(tmp_path / "tty" / "frame_%04d.exr"))
    assert code == 0, written
    assert "3/3" in written and "100%" in written and "frame/s" in written, written
    piped = run_cli(*SEQUENCE, "--out", str(tmp_path / "piped" / "frame_%04d.exr"))
    assert piped.returncode == 0 and piped.stderr == "" and piped.stdout == ""


def test_verbose_prints_one_line_per_frame_instead_of_the_bar(tmp_path):
    code, written = run_cli_on_terminal(*SEQUENCE, "-v", "--out", str(tmp_path / "tty" / "frame_%04d.exr"))
    assert code == 0, written
    assert [FRAME_LINE.match(line).groups() for line in written.splitlines()] == [("0", "0"), ("1", "1"), ("2", "2")]
    piped = run_cli(*SEQUENCE, "--verbose", "--out", str(tmp_path / "piped" / "frame_%04d.exr"))
    assert piped.returncode == 0 and len(piped.stderr.splitlines()) == 3, piped.stderr
    assert all(FRAME_LINE.match(line) for line in piped.stderr.splitlines())


def test_a_batch_shows_a_progress_bar_on_a_terminal_and_lines_with_verbose(tmp_path):
    batch = ("batch", str(SHOWCASE), "--time", "0:1:1", "--width", "32", "--height", "18", "--probe-size", "8")
    code, written = run_cli_on_terminal(*batch, "--out", str(tmp_path / "bar"))
    assert code == 0, written
    assert "2/2" in written and "100%" in written, written
    verbose = run_cli(*batch, "-v", "--out", str(tmp_path / "lines"))
    assert verbose.returncode == 0, verbose.stderr
    assert sorted(FRAME_LINE.match(line).groups() for line in verbose.stderr.splitlines()) == [("0", "0"), ("1", "1")]
    failed = run_cli_on_terminal("render", str(SHOWCASE), "--time", "0:2:1", "--camera", "/Nope", "--out",
                                 str(tmp_path / "bad" / "frame_%04d.exr"))
    assert failed[0] == 2 and "Traceback" not in failed[1]


def test_info_prints_the_scene_as_json():
    result = run_cli("info", str(ROOM))
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    assert {"time_range", "fps", "up_axis", "cameras", "lights", "probes", "reflective", "triangles"} <= set(info)
    assert [p["path"] for p in info["probes"]] == ["/World/RoomProbe"]


SKIPPED = REPO / "api_tests" / "scenes" / "skipped_features.usda"


def test_warnings_are_listed_by_info_and_printed_on_stderr_unless_quiet(tmp_path):
    result = run_cli("info", str(SKIPPED))
    assert result.returncode == 0, result.stderr
    warnings = json.loads(result.stdout)["warnings"]
    assert {"prim": "/World/Subdivided", "feature": "subdivision", "detail": "catmullClark drawn as its cage"} in warnings
    lines = result.stderr.strip().splitlines()
    assert lines == [f"warning: {w['prim']}: {w['feature']}: {w['detail']}" for w in warnings]
    assert "warning: /World/Subdivided: subdivision: catmullClark drawn as its cage" in lines
    quiet = run_cli("info", str(SKIPPED), "--quiet")
    assert quiet.returncode == 0 and quiet.stderr == "" and json.loads(quiet.stdout)["warnings"] == warnings

    stats = tmp_path / "stats.json"
    rendered = run_cli("render", str(SKIPPED), "--width", "32", "--height", "18", "--reflections", "none",
                       "--stats", str(stats), "--out", str(tmp_path / "frame.png"))
    assert rendered.returncode == 0, rendered.stderr
    assert rendered.stderr.strip().splitlines() == lines
    assert json.loads(stats.read_text())["warnings"] == len(warnings)
    baked = run_cli("bake", str(SKIPPED), "--position", "0,0,1", "--size", "4", "--quiet", "--stats", str(stats),
                    "--out", str(tmp_path / "bake"))
    assert baked.returncode == 0 and baked.stderr == "", baked.stderr
    assert json.loads(stats.read_text())["warnings"] == len(warnings)


@pytest.mark.parametrize("command", ["render", "bake", "info", "batch"])
def test_every_option_of_every_command_has_help(command):
    from renderer.cli import build_parser

    [commands] = [action for action in build_parser()._actions if action.dest == "command"]
    parser = commands.choices[command]
    undocumented = [action.option_strings or action.dest for action in parser._actions if not action.help]
    assert undocumented == []
    help_text = parser.format_help()
    for action in parser._actions:
        if action.default not in (None, False, argparse.SUPPRESS) and action.option_strings:
            assert str(action.default) in help_text, action.option_strings  # the help names the default


def test_a_negative_position_parses(tmp_path):
    result = run_cli("bake", str(ROOM), "--position", "-0.2,0.67,0", "--size", "4", "--out", str(tmp_path / "bake"))
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "bake" / "px.exr").exists()


def test_service_help_is_the_whole_description():
    result = subprocess.run([sys.executable, "-m", "service", "--help"], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert result.returncode == 0 and "a second signal exits at once." in " ".join(result.stdout.split())
