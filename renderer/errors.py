"""Errors the renderer raises for bad input. Each carries a category that maps to one exit code
(CLI: 2) and one HTTP status (service), and a one-line message naming the problem."""

from __future__ import annotations


class RenderError(Exception):
    """Base of every input error. `category` is one of the keys of HTTP_STATUS."""

    category = "bad_option"

    def __init__(self, message: str, problems: list[str] | None = None):
        super().__init__(message)
        self.message = message
        self.problems = list(problems or [])


class BadOption(RenderError):
    """An option or argument is out of range or malformed (HTTP 400)."""

    category = "bad_option"


class NotFound(RenderError):
    """A scene file, prim, camera, probe or bake does not exist (HTTP 404)."""

    category = "not_found"


class InvalidScene(RenderError):
    """The USD is unreadable or unsafe; `problems` holds USD's own diagnostics (HTTP 422)."""

    category = "invalid_scene"


class TooLarge(RenderError):
    """An image, texture or scene exceeds a configured limit (HTTP 413)."""

    category = "too_large"


HTTP_STATUS = {"bad_option": 400, "not_found": 404, "invalid_scene": 422, "too_large": 413}
