"""Small .fap texts for tests, built from parts so each variant is easy to see."""

from __future__ import annotations


def mask_line(faps: list[int], flags: int = 68) -> str:
    return " ".join("1" if n in faps else "0" for n in range(1, flags + 1))


def fap_text(
    frames: list[tuple[int, dict[int, int]]],
    *,
    header: str | None = "2.1 test 25 {n}",
    flags: int = 68,
    newline: str = "\n",
    viseme: dict[int, list[int]] | None = None,
    expression: dict[int, list[int]] | None = None,
) -> str:
    """A file with one (frame number, {fap: value}) pair per frame.

    ``viseme``/``expression`` map a frame position to the values written for FAP 1/FAP 2
    (4/6 numbers for the standard layout, 1 for the compact one).
    """
    lines = []
    if header is not None:
        lines.append(header.format(n=len(frames)))
    for position, (number, values) in enumerate(frames):
        faps = sorted(values)
        tokens = [str(number)]
        if viseme and position in viseme:
            faps = [1, *faps]
            tokens += [str(v) for v in viseme[position]]
        if expression and position in expression:
            faps = sorted({2, *faps})
            tokens += [str(v) for v in expression[position]]
        lines.append(mask_line(faps, flags))
        tokens += [str(values[n]) for n in sorted(values)]
        lines.append(" ".join(tokens))
    return newline.join(lines) + newline
