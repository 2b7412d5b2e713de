"""The fuzz target for .fap streams (see `fuzz.py`): hostile variants of the sample and corpus
streams, read every way fapstream reads.

A case conforms when every way of reading it gives the same answer, and that answer is a stream or
a `FapFormatError` naming the file. The ways: `read` (as a user calls it), `read` and `iter_frames`
with the compiled kernel forced on (streaming in small pieces, so that chunk boundaries fall
everywhere), the line decoder alone, and `validate`, which must report an error exactly when `read`
refuses. Strict reading must agree with `validate(strict=True)` too, and a stream that is read must
write and read back as itself, and as its standard form pass strict validation.
"""

from __future__ import annotations

import bz2
import gzip
import random
import re
import warnings
from pathlib import Path

import fuzz_core

import fapstream
from fapstream import FapFormatError
from fapstream._ways import by_lines, kernel_forced, streamed

ROOT = Path(__file__).resolve().parents[1]
CORPUS = ROOT.parent / "shared" / "corpus" / "fap"


def seeds() -> list[Path]:
    return sorted((ROOT / "samples").glob("*.fap")) + sorted(CORPUS.glob("*/*.fap"))


# -- mutations -------------------------------------------------------------------------------------

_TOKEN = re.compile(rb"[^ \t\r\n]+")

HUGE = [
    str(2**31 - 1),
    str(2**31),
    str(-(2**31)),
    str(-(2**31) - 1),
    str(2**32),
    str(2**63 - 1),
    str(2**63),
    str(-(2**63)),
    str(-(2**63) - 1),
    str(2**64),
    "9" * 19,
    "9" * 20,
    "1" + "0" * 308,
    "9" * 400,
    "9" * 4299,
    "9" * 4301,
    "9" * 5000,
    "-" + "9" * 5000,
    "0" * 5000 + "1",
    "9" * 400 + ".5",
    "0." + "9" * 5000,
    "1" * 310 + "." + "1" * 310,
    "2147483647.5",
    "-2147483648.5",
    str(43_000_000_010),
]
ODD = [
    "nan",
    "NaN",
    "inf",
    "-inf",
    "Infinity",
    "1e999",
    "1e5",
    "1E-5",
    "0x10",
    "1_000",
    "١٢",
    "²",
    "½",
    "+-1",
    "--1",
    "-",
    "+",
    "1.",
    ".5",
    "-.5",
    "5-",
    "1,5",
    "٣",
    "0" * 69,
    "",
]
ENDS = [b"\n", b"\r\n", b"\r", b"\n\r", b"\r\r\n"]
JUNK = [b"\x00", b"\x0b", b"\x0c", b"\x1c", b"\xc2\x85", b"\xe2\x80\xa8", b"\xa0", b"\xef\xbb\xbf"]


def _lines(data: bytes) -> list[bytes]:
    return data.splitlines(keepends=True)


def _pick_token(data: bytes, rng: random.Random) -> re.Match | None:
    tokens = list(_TOKEN.finditer(data))
    return rng.choice(tokens) if tokens else None


def _replace_token(data: bytes, rng: random.Random, values: list[str]) -> bytes:
    token = _pick_token(data, rng)
    if token is None:
        return data
    return data[: token.start()] + rng.choice(values).encode() + data[token.end() :]


def excerpt(data: bytes, rng: random.Random) -> bytes:
    """The header and a window of a few frames (small cases run fast and vary more)."""
    lines = _lines(data)
    if len(lines) < 8:
        return data
    start = rng.randrange(1, len(lines) - 2)
    return b"".join(lines[:1] + lines[start : start + rng.randint(2, 80)])


def flip_bytes(data: bytes, rng: random.Random) -> bytes:
    out = bytearray(data)
    for _ in range(rng.randint(1, 8)):
        if out:
            at = rng.randrange(len(out))
            out[at] = (
                rng.randrange(256) if rng.random() < 0.5 else out[at] ^ (1 << rng.randrange(8))
            )
    return bytes(out)


def truncate(data: bytes, rng: random.Random) -> bytes:
    if not data:
        return data
    if rng.random() < 0.5:  # inside the last line, often inside its last number
        return data[: max(0, len(data) - rng.randint(1, 6))]
    return data[: rng.randrange(len(data))]


def delete_lines(data: bytes, rng: random.Random) -> bytes:
    lines = _lines(data)
    for _ in range(rng.randint(1, 3)):
        if lines:
            del lines[rng.randrange(len(lines))]
    return b"".join(lines)


def duplicate_lines(data: bytes, rng: random.Random) -> bytes:
    lines = _lines(data)
    if not lines:
        return data
    at = rng.randrange(len(lines))
    block = lines[at : at + rng.randint(1, 4)]
    times = rng.choice([1, 2, 3, 50, 500])
    return b"".join(lines[:at] + block * times + lines[at:])


def swap_lines(data: bytes, rng: random.Random) -> bytes:
    lines = _lines(data)
    if len(lines) > 1:
        i, j = rng.randrange(len(lines)), rng.randrange(len(lines))
        lines[i], lines[j] = lines[j], lines[i]
    return b"".join(lines)


def huge_number(data: bytes, rng: random.Random) -> bytes:
    return _replace_token(data, rng, HUGE)


def odd_number(data: bytes, rng: random.Random) -> bytes:
    return _replace_token(data, rng, ODD)


def _frames(lines: list[bytes]) -> list[int]:
    """Indices of lines that look like mask lines (68 or 69 flags)."""
    return [i for i, line in enumerate(lines) if len(line.split()) in (68, 69)]


def high_level(data: bytes, rng: random.Random) -> bytes:
    """FAP 1 and/or FAP 2 switched on in a frame, with 4/6 or 1 values, some far too big."""
    lines = _lines(data)
    masks = [i for i in _frames(lines) if i + 1 < len(lines)]
    if not masks:
        return data
    i = rng.choice(masks)
    flags = lines[i].split()
    which = rng.choice([[0], [1], [0, 1]])
    for k in which:
        flags[k] = b"1"
    end = lines[i][len(lines[i].rstrip(b"\r\n")) :] or b"\n"
    lines[i] = b" ".join(flags) + end
    value = lines[i + 1].split()
    if not value:
        return b"".join(lines)
    choices = ["0", "1", "14", "15", "63", "64", "-1", *HUGE[:12], "100000", "201240", "1.5"]
    inserted = []
    for k in which:
        count = rng.choice([1, 4 if k == 0 else 6, 2, 5])
        inserted += [rng.choice(choices) for _ in range(count)]
    value[1:1] = [v.encode() for v in inserted]
    ending = lines[i + 1][len(lines[i + 1].rstrip(b"\r\n")) :]
    lines[i + 1] = b" ".join(value) + ending
    return b"".join(lines)


def frame_number(data: bytes, rng: random.Random) -> bytes:
    lines = _lines(data)
    masks = [i for i in _frames(lines) if i + 1 < len(lines)]
    if not masks:
        return data
    i = rng.choice(masks) + 1
    value = lines[i].split(b" ", 1)
    numbers = [*HUGE[:17], "-1", "-0", "0", "1", "+3", "000000000000000000000007", "1.0"]
    value[0] = rng.choice(numbers).encode()
    lines[i] = b" ".join(value)
    return b"".join(lines)


def line_ends(data: bytes, rng: random.Random) -> bytes:
    lines = _lines(data)
    every = rng.random() < 0.5
    end = rng.choice(ENDS)
    for k, line in enumerate(lines):
        if every or rng.random() < 0.2:
            lines[k] = line.rstrip(b"\r\n") + (end if every else rng.choice(ENDS))
    if rng.random() < 0.2 and lines:  # a stray CR inside a line
        k = rng.randrange(len(lines))
        cut = rng.randrange(len(lines[k]) + 1)
        lines[k] = lines[k][:cut] + b"\r" + lines[k][cut:]
    return b"".join(lines)


def reencode(data: bytes, rng: random.Random) -> bytes:
    text = data.decode("latin-1")
    kind = rng.choice(["utf-16", "utf-16-le", "utf-16-be", "utf-32", "gzip", "bz2", "bom", "half"])
    if kind == "gzip":
        return gzip.compress(data)
    if kind == "bz2":
        return bz2.compress(data)
    if kind == "bom":
        return b"\xef\xbb\xbf" + data
    if kind == "half":  # UTF-16 cut to an odd length
        encoded = text.encode("utf-16-le")
        return encoded[: rng.randrange(1, max(2, len(encoded)))]
    return text.encode(kind)


def header(data: bytes, rng: random.Random) -> bytes:
    """A header that lies: about the frame count, the rate, the version or the name."""
    lines = _lines(data)
    if not lines:
        return data
    end = lines[0][len(lines[0].rstrip(b"\r\n")) :] or b"\n"
    tokens = lines[0].split()
    if len(tokens) < 3 or len(tokens) in (68, 69):
        tokens = [b"2.1", b"x", b"25", b"1"]
    field = rng.choice(["count", "fps", "version", "name"])
    if field == "count":
        tokens[-1] = rng.choice(["0", "1", "-1", "999999", *HUGE[:17], "1.5"]).encode()
    elif field == "fps":
        fps = ["0", "-25", "nan", "inf", "1e-320", "5e-324", "1e308", "9" * 400, "0.5", "25.0"]
        tokens[-2] = rng.choice(fps).encode()
    elif field == "version":
        versions = ["2.0", "2.2", "nan", "inf", "x", "9" * 5000, "2", "-2.0", "2e0"]
        tokens[0] = rng.choice(versions).encode()
    else:
        names = [b"", b"two words", b"a#b", b"\xe9t\xe9", b"C:\\My Files\\take 1", b"0 1 0"]
        tokens[1:-2] = [rng.choice(names)]
    lines[0] = b" ".join(tokens) + end
    return b"".join(lines)


def mask_length(data: bytes, rng: random.Random) -> bytes:
    lines = _lines(data)
    masks = _frames(lines)
    if not masks:
        return data
    i = rng.choice(masks)
    flags = lines[i].split()
    change = rng.choice(["drop", "add", "add1", "two", "zero-one", "empty"])
    if change == "drop":
        flags = flags[: rng.randint(0, len(flags) - 1)]
    elif change == "add":
        flags += [b"0"] * rng.randint(1, 3)
    elif change == "add1":
        flags = flags[:68] + [b"1"]
    elif change == "two":
        flags[rng.randrange(len(flags))] = b"2"
    elif change == "zero-one":
        flags[rng.randrange(len(flags))] = b"01"
    else:
        flags = []
    end = lines[i][len(lines[i].rstrip(b"\r\n")) :]
    lines[i] = b" ".join(flags) + end
    return b"".join(lines)


def insert_oddities(data: bytes, rng: random.Random) -> bytes:
    """A comment, a blank line, tabs, a control character or a long line somewhere."""
    lines = _lines(data) or [b""]
    k = rng.randrange(len(lines))
    kind = rng.choice(["comment", "blank", "tabs", "junk", "long", "headerless"])
    if kind == "comment":
        lines.insert(k, b"# a comment 1 2 3\n")
    elif kind == "blank":
        lines.insert(k, rng.choice([b"\n", b"   \n", b"\t\n"]))
    elif kind == "tabs":
        lines[k] = lines[k].replace(b" ", b"\t")
    elif kind == "junk":
        cut = rng.randrange(len(lines[k]) + 1)
        lines[k] = lines[k][:cut] + rng.choice(JUNK) + lines[k][cut:]
    elif kind == "long":
        lines.insert(k, b" ".join([b"0"] * rng.choice([67, 68, 69, 5000, 100_000])) + b"\n")
    else:
        lines = lines[1:]
    return b"".join(lines)


MUTATIONS = [
    flip_bytes,
    truncate,
    delete_lines,
    duplicate_lines,
    swap_lines,
    huge_number,
    odd_number,
    high_level,
    frame_number,
    line_ends,
    reencode,
    header,
    mask_length,
    insert_oddities,
]


def mutate(data: bytes, rng: random.Random) -> bytes:
    if rng.random() < 0.7:
        data = excerpt(data, rng)
    for mutation in rng.sample(MUTATIONS, rng.choice([1, 1, 2, 3])):
        data = mutation(data, rng)
    return data


# -- reading every way -----------------------------------------------------------------------------


class Disagreement(AssertionError):
    """Two ways of reading one file gave different answers (a silent misread in one of them)."""


def _outcome(decode, filename: str) -> tuple:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            stream = decode()
        except FapFormatError as error:
            if error.filename != filename:
                raise Disagreement(f"the error names {error.filename!r}, not the file") from error
            return ("error", str(error), error)
    arrays = (stream.frame_numbers, stream.mask, stream.values, stream.viseme, stream.expression)
    plain = tuple(array.tobytes() for array in arrays) + tuple(a.shape for a in arrays)
    facts = (stream.fps, stream.name, stream.version, tuple(stream.variant.deviations()))
    return ("ok", plain, facts, tuple(str(w.message) for w in caught), stream)


def _same(outcomes: dict[str, tuple], what: str) -> tuple:
    (first_way, first), *rest = outcomes.items()
    for way, outcome in rest:
        if outcome[:-1] != first[:-1]:
            raise Disagreement(f"{what}: {way} gave {outcome[:2]!r}, {first_way} {first[:2]!r}")
    return first


def _read_every_way(path: Path, strict: bool) -> tuple:
    """The outcome all ways of reading agree on, and validate's problems; or Disagreement."""
    name = str(path)
    ways = {"read": _outcome(lambda: fapstream.read(path, strict=strict), name)}
    ways["line decoder"] = _outcome(lambda: by_lines(path, strict=strict), name)
    checked = list(map(str, fapstream.validate(path, strict=strict)))
    with kernel_forced():
        ways["read, kernel"] = _outcome(lambda: fapstream.read(path, strict=strict), name)
    # Pieces of a few frames each: a chunk boundary falls somewhere new in every few frames.
    with kernel_forced(piece_bytes=997):
        ways["iter_frames, kernel"] = _outcome(lambda: streamed(path, strict=strict), name)
        checked_by_kernel = list(map(str, fapstream.validate(path, strict=strict)))
    outcome = _same(ways, f"strict={strict}")
    if checked_by_kernel != checked:
        raise Disagreement(f"strict={strict}: validate differs with the kernel")
    if (outcome[0] == "error") != any(line.endswith("[error]") for line in checked):
        raise Disagreement(f"strict={strict}: read gave {outcome[1]!r}, validate {checked}")
    return outcome


def run(path: Path) -> None:
    """Read ``path`` every way; raise the FapFormatError they all agree on, or Disagreement."""
    lenient, strict = _read_every_way(path, False), _read_every_way(path, True)
    if strict[0] == "ok" and (lenient[:2] != strict[:2] or lenient[2][:3] != strict[2][:3]):
        raise Disagreement("strict and lenient reading give different streams")
    if lenient[0] == "error":
        raise lenient[2]
    scaled = _outcome(lambda: fapstream.read(path, v20_scaling=True), str(path))
    if scaled[0] == "error":
        raise Disagreement(f"v20_scaling refuses a file read without it: {scaled[1]}")
    _round_trips(lenient[-1])


def _round_trips(stream: fapstream.FapStream) -> None:
    """A stream that was read writes and reads back as itself; its standard form passes strictly."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        again = fapstream.read(text=fapstream.format_stream(stream))
        if again != stream:
            raise Disagreement("format_stream then read does not give the stream back")
        if len(stream) and stream.frame_numbers[-1] - stream.frame_numbers[0] < 10_000:
            standard = fapstream.format_stream(fapstream.standard_form(stream))
            left = [
                p for p in fapstream.validate(text=standard, strict=True) if p.severity != "note"
            ]
            if left:
                raise Disagreement(f"the standard form fails validate --strict: {left[0]}")


TARGETS = {
    "fap": fuzz_core.Target(
        name="fap",
        seeds=seeds,
        mutate=mutate,
        suffix=".fap",
        run=run,
        allowed=(FapFormatError,),
    )
}
