"""`python -m renderer render | bake | info | batch` (SPEC §5). Every error ends in exit code 2 and
one line on stderr naming the problem, never a traceback; each warning of the scene is one
`warning: PRIM: FEATURE: DETAIL` line on stderr unless --quiet."""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import statistics
import sys
from pathlib import Path

from .errors import BadOption, RenderError
from .options import (
    BAKE_FORMATS,
    BAKE_TONEMAP,
    CONFORMS,
    DEBUG_VIEWS,
    DEFAULT_PURPOSES,
    FALLBACK_LIGHTS,
    LAYOUTS,
    LIGHTING_MODES,
    PRESETS,
    PURPOSES,
    REFLECTION_MODES,
    STRATEGIES,
    TONEMAPS,
    BakeOptions,
    RenderOptions,
    check_purposes,
)
from .scene.cache import CACHE_DIR_ENV

EXIT_USAGE = 2


NEGATIVE_VALUE = re.compile(r"^-\.?\d")


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line and exit code 2."""

    def error(self, message: str):
        raise BadOption(f"{self.prog}: {message}")


def parse_time_range(text: str) -> list[float]:
    """A:B:STEP -> [A, A + STEP, ...] up to and including B (within half a step's rounding)."""
    from .batch import time_codes

    parts = text.split(":")
    if len(parts) != 3:
        raise BadOption(f"--time range must be A:B:STEP (got {text!r})")
    start, end, step = (parse_number(p, "--time") for p in parts)
    return time_codes(start, end, step, name="--time range")


def parse_number(text: str, name: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise BadOption(f"{name} must be a number (got {text!r})") from None
    if not math.isfinite(value):
        raise BadOption(f"{name} must be finite (got {text})")
    return value


def parse_position(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    if len(parts) != 3:
        raise BadOption(f"--position must be X,Y,Z (got {text!r})")
    x, y, z = (parse_number(p, "--position") for p in parts)
    return x, y, z


def parse_purposes(text: str) -> tuple[str, ...]:
    """default,render -> ("default", "render"); BadOption for anything but PURPOSES."""
    return check_purposes([part.strip() for part in text.split(",")])


def add_scene_options(parser: argparse.ArgumentParser) -> None:
    """The options every command takes (SPEC §5)."""
    parser.add_argument("--fallback-light", choices=FALLBACK_LIGHTS, default="auto",
                        help="light a stage that has no light with a camera light and a neutral environment (auto)")
    parser.add_argument("--conform", choices=CONFORMS, default="fit",
                        help="how the camera's aperture meets the image's aspect (CameraUtil's policies; fit shows all of it)")
    parser.add_argument("--purposes", default=",".join(DEFAULT_PURPOSES),
                        help=f"the UsdGeom purposes drawn, a comma list of {', '.join(PURPOSES)} (default,render)")
    parser.add_argument("--quiet", action="store_true", help="no warning lines on stderr")


def add_cache_option(parser: argparse.ArgumentParser) -> None:
    """--cache-dir of the commands that load a scene to draw it (renderer/scene/cache.py)."""
    parser.add_argument("--cache-dir", metavar="DIR", default=os.environ.get(CACHE_DIR_ENV),
                        help=f"keep processed scenes (geometry, clusters, decoded textures) here for later runs "
                             f"(default ${CACHE_DIR_ENV}, else none)")


def add_verbose_option(parser: argparse.ArgumentParser) -> None:
    """-v of the commands that render many items (a sequence, a batch)."""
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="one stderr line per frame (its time code and milliseconds) instead of the progress bar")


def attach_negative_values(argv: list[str]) -> list[str]:
    """`--position -0.2,0.67,0` as `--position=-0.2,0.67,0`: argparse reads a value that starts with
    `-` and is not one plain number as another option."""
    attached: list[str] = []
    for arg in argv:
        if attached and attached[-1].startswith("--") and "=" not in attached[-1] and NEGATIVE_VALUE.match(arg):
            attached[-1] = f"{attached[-1]}={arg}"
        else:
            attached.append(arg)
    return attached


def build_parser() -> OneLineParser:
    parser = OneLineParser(prog="python -m renderer", description="Headless renderer of USD scenes with dynamic reflection probes.")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)

    render = commands.add_parser("render", help="render a frame or a sequence")
    render.add_argument("scene", help="a .usd, .usda, .usdc or .usdz file")
    render.add_argument("--time", help="a time code, or A:B:STEP for a sequence (with --out pattern_%%04d.exr)")
    render.add_argument("--camera", metavar="PRIM", help="a UsdGeom.Camera prim path (default: the first camera, else a view of the whole stage)")
    render.add_argument("--width", type=int, help="default 1280, or from --height and the camera's aspect")
    render.add_argument("--height", type=int, help="default 720, or from --width and the camera's aspect")
    render.add_argument("--reflections", choices=REFLECTION_MODES, default="parallax", help="%(default)s by default")
    render.add_argument("--lighting", choices=LIGHTING_MODES, default="lights", help="%(default)s by default")
    render.add_argument("--bounces", type=int, default=1, help="probe capture bounces (default %(default)s)")
    render.add_argument("--probe-size", type=int, metavar="N", help="face size of every probe (default: each probe's own resolution)")
    render.add_argument("--strategy", choices=STRATEGIES, default="auto", help="cube capture; %(default)s (the default) measures the fastest")
    render.add_argument("--exposure", type=float, default=0.0, metavar="EV", help="PNG only: EV before the tonemap (default %(default)s)")
    render.add_argument("--tonemap", choices=TONEMAPS, default="aces", help="PNG only (default %(default)s)")
    render.add_argument("--debug", choices=DEBUG_VIEWS, help="an overlay instead of the shaded frame (default none)")
    render.add_argument("--repeat", type=int, default=1, metavar="K", help="render K times, report the median (benchmarks; default %(default)s)")
    render.add_argument("--stats", metavar="FILE.json", help="write timing stats as JSON")
    render.add_argument("--out", required=True, help="FILE.png or FILE.exr")
    add_verbose_option(render)
    add_scene_options(render)
    add_cache_option(render)

    bake = commands.add_parser("bake", help="bake a probe's cubemap")
    bake.add_argument("scene", help="a .usd, .usda, .usdc or .usdz file")
    where = bake.add_mutually_exclusive_group(required=True)
    where.add_argument("--probe", metavar="PRIM", help="the probe prim to bake")
    where.add_argument("--position", metavar="X,Y,Z", help="bake at this world position, e.g. -0.2,0.67,0")
    bake.add_argument("--time", help="a time code (default: the stage's startTimeCode)")
    bake.add_argument("--size", type=int, metavar="N", help="face size (default: the probe's resolution)")
    bake.add_argument("--layout", choices=LAYOUTS, default="faces", help="%(default)s by default; cube and latlong: EXR only")
    bake.add_argument("--format", choices=BAKE_FORMATS, default="exr", help="%(default)s by default")
    bake.add_argument("--mips", action="store_true", help="also write the prefiltered mip levels")
    bake.add_argument("--float", action="store_true", help="32-bit float EXR (default half)")
    bake.add_argument("--strategy", choices=STRATEGIES, default="auto", help="cube capture; %(default)s (the default) measures the fastest")
    bake.add_argument("--reflections", choices=REFLECTION_MODES, default="parallax", help="%(default)s by default")
    bake.add_argument("--lighting", choices=LIGHTING_MODES, default="lights", help="%(default)s by default")
    bake.add_argument("--bounces", type=int, default=1, help="probe capture bounces (default %(default)s)")
    bake.add_argument("--exposure", type=float, default=0.0, help="PNG files only: EV before the tonemap and sRGB")
    bake.add_argument("--tonemap", choices=TONEMAPS, default=BAKE_TONEMAP, help="PNG files only (default none)")
    bake.add_argument("--preset", choices=PRESETS, default="raw",
                      help="also write what an engine loads with no fix-up (raw: the SPEC §4 files only)")
    bake.add_argument("--stats", metavar="FILE.json", help="write timing stats as JSON")
    bake.add_argument("--out", required=True, help="output folder")
    add_scene_options(bake)
    add_cache_option(bake)

    info = commands.add_parser("info", help="print what a scene holds, as JSON")
    info.add_argument("scene", help="a .usd, .usda, .usdc or .usdz file")
    add_scene_options(info)

    batch = commands.add_parser("batch", help="render a sequence (or bake probes over time) on local workers or Ray")
    batch.add_argument("scene", help="a .usd, .usda, .usdc or .usdz file")
    batch.add_argument("--time", required=True, help="A:B:STEP, the time codes A, A + STEP, ... up to B")
    batch.add_argument("--probe", nargs="+", help="bake these probes at every time instead of rendering frames")
    batch.add_argument("--executor", choices=("local", "ray"), default="local", help="%(default)s by default")
    batch.add_argument("--address", help="Ray cluster address (default $RAY_ADDRESS, else a local Ray instance)")
    batch.add_argument("--ray-token-file", metavar="PATH",
                       help="the Ray cluster's authentication token (default Ray's own: $RAY_AUTH_TOKEN, "
                            "$RAY_AUTH_TOKEN_PATH, ~/.ray/auth_token)")
    batch.add_argument("--workers", type=int, help="local worker processes (default 1) or Ray actors (default one per GPU, else per CPU)")
    batch.add_argument("--max-chunk", type=int, help="at most this many items per chunk")
    batch.add_argument("--width", type=int, help="default 1280, or from --height and the camera's aspect")
    batch.add_argument("--height", type=int, help="default 720, or from --width and the camera's aspect")
    batch.add_argument("--camera", metavar="PRIM", help="a UsdGeom.Camera prim path (default: the first camera, else a view of the whole stage)")
    batch.add_argument("--reflections", choices=REFLECTION_MODES, default="parallax", help="%(default)s by default")
    batch.add_argument("--lighting", choices=LIGHTING_MODES, default="lights", help="%(default)s by default")
    batch.add_argument("--bounces", type=int, default=1, help="probe capture bounces (default %(default)s)")
    batch.add_argument("--probe-size", type=int, help="frames: face size of every probe")
    batch.add_argument("--size", type=int, help="bakes: face size")
    batch.add_argument("--layout", choices=LAYOUTS, default="faces", help="bakes: %(default)s by default; cube and latlong: EXR only")
    batch.add_argument("--strategy", choices=STRATEGIES, default="auto", help="cube capture; %(default)s (the default) measures the fastest")
    batch.add_argument("--out", required=True, help="output folder: frame_%%04d.exr, or <probe-name>/t<time>/ per bake")
    add_verbose_option(batch)
    add_scene_options(batch)
    return parser


def scene_file(path: str) -> str:
    if not Path(path).is_file():
        raise BadOption(f"scene file not found: {path}")
    return path


def output_format(path: str) -> str:
    suffix = Path(path).suffix.lower()
    if suffix not in (".png", ".exr"):
        raise BadOption(f"--out must end in .png or .exr (got {path!r})")
    return suffix[1:]


def render_options(args) -> RenderOptions:
    return RenderOptions(camera=args.camera, width=args.width, height=args.height, reflections=args.reflections,
                         lighting=args.lighting, bounces=args.bounces, probe_size=args.probe_size,
                         strategy=args.strategy, exposure=args.exposure, tonemap=args.tonemap, debug=args.debug,
                         fallback_light=args.fallback_light, conform=args.conform,
                         purposes=parse_purposes(args.purposes)).validate()


def print_warnings(args, warnings: list[dict]) -> None:
    """SPEC §2: one stderr line per warning of the scene, unless --quiet."""
    if not args.quiet:
        for warning in warnings:
            print(f"warning: {warning['prim']}: {warning['feature']}: {warning['detail']}", file=sys.stderr)


def write_frame(path: str, result, options: RenderOptions, scene: str) -> None:
    """Encode a frame to PNG (tonemapped sRGB) or EXR (linear half float), its stats' encode phase timed."""
    from .encode import atomic_target, encode_frame

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    attributes = {"probe:scene": Path(scene).name, "probe:time": float(result.stats["time"]),
                  "probe:camera": result.stats["camera"]}
    data = encode_frame(result.image, result.stats, output_format(path), options.exposure, options.tonemap, attributes,
                        alpha=False)
    with atomic_target(path) as temporary:
        with open(temporary, "xb") as f:
            f.write(data)


def command_render(args) -> None:
    from .engine import RenderEngine

    options = render_options(args)
    scene = scene_file(args.scene)
    output_format(args.out)
    if args.repeat < 1:
        raise BadOption(f"--repeat must be at least 1 (got {args.repeat})")
    sequence = args.time is not None and ":" in args.time
    if sequence:
        times: list[float | None] = [*parse_time_range(args.time)]
    else:
        times = [None if args.time is None else parse_number(args.time, "--time")]
    if sequence and "%" not in args.out:
        raise BadOption("a --time A:B:STEP sequence needs an --out pattern such as frames/frame_%04d.exr")
    engine = RenderEngine(cache_dir=args.cache_dir)
    all_stats = []
    if sequence:
        with Progress(args.verbose, len(times), "frame") as progress:
            for index, result in enumerate(engine.render_sequence(scene, times, options)):
                write_frame(args.out % index, result, options, scene)
                all_stats.append(result.stats)
                progress.item(f"frame {index}: time {result.stats['time']:g}", result.stats["frame_ms"])
    else:
        options.time = times[0]
        runs = [engine.render(scene, options) for _ in range(args.repeat)]
        result = runs[-1]
        write_frame(args.out, result, options, scene)
        stats = result.stats
        if args.repeat > 1:
            stats = median_stats([r.stats for r in runs], result.stats["phases_ms"]["encode"])
        all_stats.append(stats)
    print_warnings(args, engine.info(scene, purposes=options.purposes)["warnings"])
    if args.stats:
        write_json(args.stats, all_stats if sequence else all_stats[0])


def median_stats(runs: list[dict], encode_ms: float) -> dict:
    """The last run's stats with every time replaced by the median over the runs."""
    from .gl.timing import RENDER_PHASES

    stats = dict(runs[-1])
    stats["repeat"] = len(runs)
    stats["frame_ms"] = statistics.median(r["frame_ms"] for r in runs)
    stats["wall_ms"] = statistics.median(r["wall_ms"] for r in runs)
    stats["phases_ms"] = {k: statistics.median(r["phases_ms"][k] for r in runs) for k in RENDER_PHASES}
    stats["phases_ms"]["encode"] = encode_ms
    stats["parts_ms"] = {k: statistics.median(r["parts_ms"].get(k, 0.0) for r in runs) for k in runs[-1]["parts_ms"]}
    stats["gpu_ms"] = {k: statistics.median(r["gpu_ms"].get(k, 0.0) for r in runs) for k in runs[-1]["gpu_ms"]}
    return stats


def command_bake(args) -> None:
    from .engine import RenderEngine

    scene = scene_file(args.scene)
    render = RenderOptions(reflections=args.reflections, lighting=args.lighting, bounces=args.bounces,
                           fallback_light=args.fallback_light, conform=args.conform,
                           purposes=parse_purposes(args.purposes))
    options = BakeOptions(probe=args.probe, position=parse_position(args.position) if args.position else None,
                          time=None if args.time is None else parse_number(args.time, "--time"), size=args.size,
                          layout=args.layout, format=args.format, mips=args.mips, strategy=args.strategy,
                          float32=args.float, preset=args.preset, exposure=args.exposure, tonemap=args.tonemap,
                          render=render).validate()
    engine = RenderEngine(cache_dir=args.cache_dir)
    manifest = engine.bake(scene, options, Path(args.out))
    print_warnings(args, engine.info(scene, purposes=render.purposes)["warnings"])
    if args.stats:
        write_json(args.stats, {"phases_ms": manifest["phases_ms"], "strategy": manifest["options"]["strategy_used"],
                                "gl_renderer": engine.gl_renderer, "files": manifest["files"],
                                "fallback_light": manifest["options"]["fallback_light_used"],
                                "warnings": manifest["options"]["scene_warnings"]})


def command_info(args) -> None:
    from .scene.stage import open_scene

    info = open_scene(scene_file(args.scene)).info(args.fallback_light, parse_purposes(args.purposes))
    print_warnings(args, info["warnings"])
    print(json.dumps(info, indent=2))


def write_json(path: str, data) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(data, indent=2))


def command_batch(args) -> None:
    from .batch import BatchSpec, ItemStore, make_executor, run_batch

    scene = scene_file(args.scene)
    times = parse_time_range(args.time)
    render = RenderOptions(camera=args.camera, width=args.width, height=args.height, reflections=args.reflections,
                           lighting=args.lighting, bounces=args.bounces, probe_size=args.probe_size,
                           strategy=args.strategy, fallback_light=args.fallback_light, conform=args.conform,
                           purposes=parse_purposes(args.purposes)).validate()
    if args.probe:
        bake = BakeOptions(probe=args.probe[0], size=args.size, layout=args.layout, strategy=args.strategy,
                           render=render).validate()
        spec = BatchSpec("bakes", scene, tuple(times), render, bake, tuple(args.probe))
    else:
        spec = BatchSpec("frames", scene, tuple(times), render)
    executor = make_executor(args.executor, args.workers, args.address, args.ray_token_file)
    noun = "bake" if args.probe else "frame"
    with Progress(args.verbose, spec.total, noun, len(ItemStore(args.out).committed())) as progress:
        def on_item(record: dict) -> None:
            probe = f" {record['probe']}" if record["probe"] else ""
            progress.item(f"{noun} {record['index']}: time {record['time']:g}{probe}", record["timings"]["item_ms"])

        report = run_batch(spec, args.out, executor, args.max_chunk, on_item=on_item)
    if not args.quiet:
        from .scene.stage import open_scene

        print_warnings(args, open_scene(scene).info(render.fallback_light, render.purposes)["warnings"])
    if report.failed:
        index, error = min(report.failed.items())
        raise RenderError(f"{len(report.failed)} of {spec.total} items failed; item {index}: {error['message']}")


class Progress:
    """A sequence's or a batch's items on stderr: a tqdm bar when stderr is a terminal, or with
    --verbose one `NOUN INDEX: time T: MS ms` line per item instead; nothing otherwise."""

    def __init__(self, verbose: bool, total: int, noun: str, done: int = 0):
        from tqdm import tqdm

        self.verbose = verbose
        self.bar = tqdm(total=total, initial=done, unit=noun, file=sys.stderr,
                        disable=verbose or not sys.stderr.isatty())

    def item(self, label: str, ms: float) -> None:
        if self.verbose:
            print(f"{label}: {ms:.1f} ms", file=sys.stderr, flush=True)
        self.bar.update()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.bar.close()


COMMANDS = {"render": command_render, "bake": command_bake, "info": command_info, "batch": command_batch}


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(attach_negative_values(sys.argv[1:] if argv is None else argv))
        COMMANDS[args.command](args)
    except RenderError as exc:
        print(f"error: {exc.message}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f"error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), file=sys.stderr)
        return EXIT_USAGE
    return 0
