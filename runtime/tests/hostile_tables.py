"""A seeded generator of hostile track files and option values, for the two-CLI fuzz run.

Each table starts as a small good recording (a few agents at 10 Hz, enough for a prediction) and
gets a few mutations drawn from the defect classes of issue 17: far-off or non-finite times,
Unicode digits and spaces, ids that differ only by Unicode whitespace, line breaks other than
\\n, quotes, bad UTF-8, ragged rows, duplicates, odd option values. `table(seed)` is a pure
function of the seed, so a failing case is replayed from its number.
"""
from __future__ import annotations

import random
from dataclasses import dataclass

HEADER = "t,agent_id,x,y"


@dataclass(frozen=True)
class HostileTable:
    seed: int
    data: bytes
    args: tuple[str, ...]
    mutations: tuple[str, ...]


def _good_rows(rng: random.Random) -> list[list[str]]:
    rows = []
    for agent in range(rng.randint(1, 4)):
        start = rng.choice([0.0, 0.0, 1.2, 1.7e9])
        x, y = rng.uniform(-20, 20), rng.uniform(-20, 20)
        vx, vy = rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5)
        for i in range(rng.randint(5, 45)):
            t = start + i / 10
            rows.append([repr(round(t, 1)), f"p{agent}", f"{x + vx * i / 10:.4f}",
                         f"{y + vy * i / 10:.4f}"])
    if rng.random() < 0.2:
        rng.shuffle(rows)
    return rows


_NUMBERS = ["1e19", "-1e19", "1e12", "1000000000001", "nan", "inf", "-inf", "1e309", "１２",
            "\u00a01", "1\u2028", "\u30001", "1_0", "1__0", "_1", "+5", "-0", ".5", "5.", "0x10",
            "nan(1)", "1e", "--1", " 7 ", "\t3\t", "\x1c1", "1\x00", "٣", "Infinity", "+inf",
            "1,5", '"2"', ""]
_IDS = ["p0\u00a0", "\u00a0p0", "p0\u2028", "p\u00850", "p\u20290", "p0 ", " p1", "", " ",
        '"a,b"', '"x""y"', '"open', "p\x000", "\ufeffp0", "ñ", "e\u0301", "𝒳", "a" * 3000,
        "p\x1cq", "p\tq"]
_BREAKS = ["\r\n", "\r", "\n\n", "\u2028", "\x85", "\x0b", "\x0c", "\x1c", "\x1e"]
_BAD_BYTES = [b"\xc0\x80", b"\xed\xa0\x80", b"\xf4\x90\x80\x80", b"\xff", b"\x80", b"\xe2\x82",
              b"\xf0\x9f\x98"]
_OPTIONS = [("--at", ["0.8", "1.2", "3.6", "0.123", "1e20", "-1e20", "nan", "inf", "-0"]),
            ("--dt-in", ["0", "-1", "nan", "-inf", "inf", "1e-9", "0.1", "10"]),
            ("--top-k", ["0", "1", "3", "20", "21", "-1"]),
            ("--time-unit", ["0.1", "1", "10", "1e300", "0", "-1", "nan"])]


def _mutate(rng: random.Random, rows: list[list[str]], kind: str) -> None:
    if not rows:
        return
    row = rng.choice(rows)
    if kind == "number":
        row[rng.choice([i for i in (0, 2, 3) if i < len(row)] or [0])] = rng.choice(_NUMBERS)
    elif kind == "id":
        row[1] = rng.choice(_IDS)
    elif kind == "ragged":
        row.append("9") if rng.random() < 0.5 else row.pop()
    elif kind == "duplicate":
        copy = list(row)
        if rng.random() < 0.5:
            copy[2] = copy[2] + "1"
        rows.insert(rng.randrange(len(rows) + 1), copy)
    elif kind == "far_time":
        row[0] = rng.choice(["1e19", "9e11", "1.5e12", "-2e12", "4e15"])


def table(seed: int) -> HostileTable:
    """The hostile table of ``seed``: file bytes, CLI options (besides --model/--out), and the
    names of the mutations applied."""
    rng = random.Random(seed)
    rows = _good_rows(rng)
    kinds = rng.choices(["number", "id", "ragged", "duplicate", "far_time", "none"],
                        k=rng.randint(0, 3))
    for kind in kinds:
        _mutate(rng, rows, kind)
    header = HEADER if rng.random() > 0.05 else rng.choice(["t,id,x,y", "t\tagent_id\tx\ty", ""])
    delimiter = "\t" if rng.random() < 0.1 else ","
    lines = [header.replace(",", delimiter)] + [delimiter.join(r) for r in rows]
    breaks = "\n"
    if rng.random() < 0.25:
        breaks = rng.choice(_BREAKS)
        kinds.append("breaks")
    text = breaks.join(lines) + ("\n" if rng.random() < 0.9 else "")
    if rng.random() < 0.1:
        text = "\ufeff" + text
        kinds.append("bom")
    data = text.encode("utf-8")
    if rng.random() < 0.08:
        at = rng.randrange(len(data) + 1)
        data = data[:at] + rng.choice(_BAD_BYTES) + data[at:]
        kinds.append("bad_utf8")
    args: list[str] = []
    for option, values in _OPTIONS:
        if rng.random() < 0.15:
            args += [option, rng.choice(values)]
            kinds.append(option)
    return HostileTable(seed, data, tuple(args), tuple(kinds))
