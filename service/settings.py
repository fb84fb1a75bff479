"""Service settings: one pydantic-settings class read from the environment (prefix PROBE_), validated
once at start-up. Sizes are bytes, durations seconds."""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from renderer.batch import ray_token_path
from renderer.errors import BadOption
from renderer.options import MAX_BOUNCES, MAX_IMAGE_SIDE

# The scenes shipped inside the package (a wheel's site-packages or a checkout alike).
BUNDLED_SCENES_DIR = Path(str(resources.files("service") / "bundled_scenes"))
MiB = 1024 * 1024


def _comma_list(value):
    """`"0,1"` or `"a, b"` from the environment → a list; a list passes through."""
    if isinstance(value, str):
        return [item.strip() for item in value.split(",") if item.strip()]
    return value


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="PROBE_", extra="forbid", validate_default=True)

    host: str = "127.0.0.1"
    port: int = Field(8000, ge=1, le=65535)
    log_level: str = Field("info", pattern="^(critical|error|warning|info|debug)$")

    workers: int = Field(1, ge=1, le=64, description="render worker processes, one RenderEngine each")
    devices: Annotated[list[int], NoDecode] = Field(
        default_factory=list,
        description="EGL device index per worker (worker i takes devices[i % len]); empty: the default device",
    )
    queue_size: int = Field(16, ge=0, le=10_000, description="requests that may wait for a worker; more → 429")
    deadline_s: float = Field(120.0, gt=0, description="per request, queue wait included; past it → 504")
    worker_start_timeout_s: float = Field(300.0, gt=0, description="context + shaders + warm-up frame")
    shutdown_timeout_s: float = Field(120.0, gt=0, description="how long SIGTERM waits for in-flight work")

    max_width: int = Field(4096, ge=1, le=MAX_IMAGE_SIDE)
    max_height: int = Field(4096, ge=1, le=MAX_IMAGE_SIDE)
    max_probe_size: int = Field(1024, ge=1, le=4096, description="cubemap face size limit, frames and bakes")
    max_bounces: int = Field(MAX_BOUNCES, ge=1, le=MAX_BOUNCES)
    max_body_bytes: int = Field(1 * MiB, ge=1024, description="JSON request bodies")
    max_upload_bytes: int = Field(64 * MiB, ge=1024, description="an uploaded USD file or .zip archive")
    max_triangles: int = Field(5_000_000, ge=1, description="per scene: its geometry (each prototype once) when it is opened, "
                                                 "and what each frame draws at its levels of detail")
    max_texture_size: int = Field(8192, ge=1, le=8192, description="texels per side")

    scenes_dir: Path = Field(BUNDLED_SCENES_DIR, description="bundled scenes: *.usda, *.usdc, *.usdz")
    data_dir: Path = Field(Path("data"), description="uploads/ and bakes/ live here (relative: to the working directory)")
    bake_retention_count: int = Field(200, ge=0, description="newest bakes kept; 0: no count limit")
    bake_retention_age_s: float = Field(0.0, ge=0, description="older bakes are deleted; 0: no age limit")
    scene_cache_bytes: int = Field(2 << 30, ge=0, description="GPU memory each worker keeps for loaded scenes (LRU)")
    disk_cache_bytes: int = Field(2 << 30, ge=0, description="processed scenes (geometry, clusters, decoded textures) "
                                  "kept on disk in data_dir/cache for later workers and restarts (LRU); 0: none")
    stats_window: int = Field(2048, ge=16, description="samples per phase in /v1/stats percentiles")
    jobs_executor: Literal["local", "ray"] = Field(
        "local", description="batch jobs run on the render workers (local) or on Ray actors at $RAY_ADDRESS (ray)")
    jobs_max_items: int = Field(100_000, ge=1, description="items per job (frames, or times × probes); more → 413")
    jobs_chunk_items: int = Field(32, ge=1, description="items a job hands one worker at a time (within deadline_s)")
    jobs_ray_actors: int = Field(0, ge=0, description="Ray actors per job; 0: one per GPU of the cluster, else per CPU")
    jobs_ray_token_file: Path | None = Field(
        None, description="the Ray cluster's authentication token; unset: Ray's own ($RAY_AUTH_TOKEN, "
                          "$RAY_AUTH_TOKEN_PATH, ~/.ray/auth_token)")

    api_key: SecretStr | None = Field(None, description="when set, /v1 needs `Authorization: Bearer KEY`")
    cors_origins: Annotated[list[str], NoDecode] = Field(default_factory=list, description="empty: CORS off")

    @field_validator("devices", "cors_origins", mode="before")
    @classmethod
    def _split_commas(cls, value):
        return _comma_list(value)

    @field_validator("api_key")
    @classmethod
    def _key_not_blank(cls, value: SecretStr | None):
        if value is not None and not value.get_secret_value().strip():
            raise ValueError("must not be blank (unset it to disable authentication)")
        return value

    @field_validator("scenes_dir")
    @classmethod
    def _scenes_dir_exists(cls, value: Path):
        if not value.is_dir():
            raise ValueError(f"{value} is not a directory")
        return value.resolve()

    @field_validator("jobs_ray_token_file")
    @classmethod
    def _token_file_readable(cls, value: Path | None):
        if value is None:
            return value
        try:
            return Path(ray_token_path(value))
        except BadOption as error:
            raise ValueError(error.message) from None

    @field_validator("data_dir")
    @classmethod
    def _data_dir_absolute(cls, value: Path):
        return value.resolve()

    @model_validator(mode="after")
    def _devices_are_indices(self):
        if any(index < 0 for index in self.devices):
            raise ValueError("devices must be EGL device indices ≥ 0")
        return self

    @model_validator(mode="after")
    def _no_unknown_variables(self):
        """A misspelt PROBE_ variable is an error, not a silently ignored setting."""
        prefix = self.model_config["env_prefix"]
        unknown = sorted(name for name in os.environ
                         if name.upper().startswith(prefix) and name[len(prefix):].lower() not in type(self).model_fields)
        if unknown:
            raise ValueError(f"unknown setting {', '.join(unknown)}")
        return self

    def device_for_worker(self, worker_index: int) -> int | None:
        return self.devices[worker_index % len(self.devices)] if self.devices else None

    @property
    def max_upload_request_bytes(self) -> int:
        """An upload request may carry the file plus multipart framing (boundaries, part headers)."""
        return self.max_upload_bytes + 64 * 1024


def describe_validation_error(error) -> str:
    """One line per bad setting: `PROBE_WORKERS: Input should be greater than or equal to 1`."""
    parts = []
    for item in error.errors():
        name = "PROBE_" + "_".join(str(p) for p in item["loc"]).upper() if item["loc"] else "settings"
        parts.append(f"{name}: {item['msg']}")
    return "; ".join(parts)
