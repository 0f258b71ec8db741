"""The one error type the runtime raises for bad input or a bad model."""
from __future__ import annotations

_ESCAPES = {"\t": "\\t", "\n": "\\n", "\r": "\\r"}


def one_line(text: str) -> str:
    """``text`` in printable ASCII: other characters as Python's ascii() escapes them (``\\x0b``,
    ``\\xf1``, ``\\u2028``), so that a message is one line whatever the input held. The C++
    library writes its messages the same way."""
    if text.isascii() and text.isprintable():
        return text
    text = "".join(_ESCAPES.get(c, f"\\x{ord(c):02x}") if c < " " or c == "\x7f" else c
                   for c in text)
    return text.encode("ascii", "backslashreplace").decode("ascii")


class GcfError(ValueError):
    """Bad input or model, with where it came from.

    ``str(err)`` is a single line of printable ASCII (`one_line`) such as
    ``tracks.csv:12: field 'x': not a number ('abc')``, fit for a command-line message. ``path``, ``line`` and ``field`` are kept for programs that handle it.
    """

    def __init__(self, message: str, *, path: str | None = None, line: int | None = None,
                 field: str | None = None) -> None:
        self.path, self.line, self.field, self.reason = path, line, field, message
        where = ""
        if path is not None:
            where = f"{path}:{line}: " if line is not None else f"{path}: "
        what = f"field '{field}': " if field is not None else ""
        super().__init__(one_line(f"{where}{what}{message}"))
