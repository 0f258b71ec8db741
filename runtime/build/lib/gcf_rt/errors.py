"""The one error type the runtime raises for bad input or a bad model."""
from __future__ import annotations


class GcfError(ValueError):
    """Bad input or model, with where it came from.

    ``str(err)`` is a single line such as ``tracks.csv:12: field 'x': not a number ('abc')``, fit for
    a command-line message. ``path``, ``line`` and ``field`` are kept for programs that handle it.
    """

    def __init__(self, message: str, *, path: str | None = None, line: int | None = None,
                 field: str | None = None) -> None:
        self.path, self.line, self.field, self.reason = path, line, field, message
        where = ""
        if path is not None:
            where = f"{path}:{line}: " if line is not None else f"{path}: "
        what = f"field '{field}': " if field is not None else ""
        super().__init__(f"{where}{what}{message}")
