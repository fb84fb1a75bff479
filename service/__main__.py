"""`python -m service [--host H] [--port P]`: the API under uvicorn. Every setting is also read from
the environment (PROBE_*). SIGTERM (or Ctrl-C) drains: new requests get 503 while queued and running
renders finish, then the server exits; a second signal exits at once."""

from __future__ import annotations

import argparse
import asyncio
import logging
import logging.config
import sys

import uvicorn
from pydantic import ValidationError

from .logs import log_config
from .main import create_app
from .settings import Settings, describe_validation_error

log = logging.getLogger("service.main")


class DrainingServer(uvicorn.Server):
    def __init__(self, config: uvicorn.Config, pool):
        super().__init__(config)
        self.pool = pool
        self._loop: asyncio.AbstractEventLoop | None = None
        self._draining = False

    async def startup(self, sockets=None) -> None:
        self._loop = asyncio.get_running_loop()
        await super().startup(sockets)

    def handle_exit(self, sig, frame) -> None:
        if self._draining or self._loop is None:
            return super().handle_exit(sig, frame)
        self._draining = True
        self.pool.begin_drain()
        loop = self._loop
        loop.call_soon_threadsafe(lambda: loop.create_task(self._drain_then_exit(sig)))

    async def _drain_then_exit(self, sig) -> None:
        log.info("draining: new requests get 503 until the %d queued and running jobs finish", self.pool.queue_depth)
        if not await self.pool.wait_idle(self.config.timeout_graceful_shutdown or 60):
            log.warning("drain timed out; exiting with work in flight")
        super().handle_exit(sig, None)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m service", description=" ".join(__doc__.split()))
    parser.add_argument("--host", help="listen address (PROBE_HOST, default 127.0.0.1)")
    parser.add_argument("--port", type=int, help="listen port (PROBE_PORT, default 8000)")
    args = parser.parse_args(argv)
    overrides = {name: value for name, value in (("host", args.host), ("port", args.port)) if value is not None}
    try:
        settings = Settings(**overrides)
    except ValidationError as error:
        print(f"python -m service: bad settings: {describe_validation_error(error)}", file=sys.stderr)
        return 2
    logging_config = log_config(settings.log_level)
    logging.config.dictConfig(logging_config)
    app = create_app(settings)
    config = uvicorn.Config(app, host=settings.host, port=settings.port, log_config=logging_config,
                            access_log=False, timeout_graceful_shutdown=int(settings.shutdown_timeout_s),
                            lifespan="on")
    DrainingServer(config, app.state.services.pool).run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
