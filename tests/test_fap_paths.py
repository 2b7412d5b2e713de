"""read, iter_frames and the line decoder agree: on every sample and corpus file, on long files
with something unusual at every place the compiled kernel hands over, and on mutated files."""

import io

import pytest
from conftest import ROOT, corpus_files
from fapfiles import fap_text, mask_line
from fappaths import assert_all_agree, kernel_forced
from hypothesis import given
from hypothesis import strategies as st

import fapstream

FILES = sorted((ROOT / "samples").glob("*.fap")) + corpus_files("fap", "*/*.fap")


@pytest.mark.slow
@pytest.mark.parametrize("path", FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_sample_and_corpus_file_decodes_the_same_every_way(path, tmp_path):
    outcome = assert_all_agree(path.read_bytes(), str(tmp_path / path.name))
    assert outcome[0] == "ok", outcome


def long_text(frames: int = 600, **options) -> str:
    """More than the kernel's threshold, so that read() and iter_frames() use it unforced."""
    rows = [(n, {3: n % 700, 4: -(n % 300), 19: n % 5, 48: 7 * n}) for n in range(frames)]
    return fap_text(rows, **options)


def edited(text: str, frame: int, change) -> str:
    """``text`` with a frame's mask and value lines replaced by ``change(mask, value)``."""
    lines = text.split("\n")
    at = 1 + 2 * frame  # after the header
    lines[at : at + 2] = [change(lines[at], lines[at + 1])]
    return "\n".join(lines)


def crlf_from(text: str, frame: int) -> str:
    lines = text.split("\n")
    at = 1 + 2 * frame
    return "\n".join(lines[:at]) + "\n" + "\r\n".join(lines[at:])


def join(*lines: str) -> str:
    return "\n".join(lines)


# One unusual thing in the middle of a long file: the kernel must hand over there, and take over
# again after it, with the same result as the line decoder.
MIDDLE = [
    ("comment", lambda m, v: join(m, v + " # note")),
    ("comment line", lambda m, v: join(m, "# between", v)),
    ("blank line", lambda m, v: join("", m, v)),
    ("CR line end", lambda m, v: m + "\r" + v),
    ("tabs", lambda m, v: join(m.replace(" ", "\t"), v)),
    ("69 flags", lambda m, v: join(m + " 0", v)),
    ("69 flags, last set", lambda m, v: join(m + " 1", v)),
    ("skipped frames", lambda m, v: join(m, "99999 " + v.split(" ", 1)[1])),
    ("decimal", lambda m, v: join(m, v + ".5")),
    ("value too big for 32 bits", lambda m, v: join(m, v + "000000")),
    (
        "value of 19 digits",
        lambda m, v: join(m, v.split(" ")[0] + " 9" * 3 + " 1234567890123456789"),
    ),
    ("value of 5000 digits", lambda m, v: join(m, v.rsplit(" ", 1)[0] + " " + "7" * 5000)),
    ("leading zeros", lambda m, v: join(m, v.split(" ")[0] + " 000000000000000000000001 2 3 4")),
    ("frame number too big", lambda m, v: join(m, "9" * 19 + " " + v.split(" ", 1)[1])),
    ("frame number beyond int64", lambda m, v: join(m, "9" * 20 + " " + v.split(" ", 1)[1])),
    ("negative frame number", lambda m, v: join(m, "-5 " + v.split(" ", 1)[1])),
    ("lone sign", lambda m, v: join(m, v + " -")),
    ("plus sign", lambda m, v: join(m, v.replace(" ", " +", 1))),
    ("letter", lambda m, v: join(m, v + "x")),
    ("count", lambda m, v: join(m, v + " 5")),
    ("mask flag 2", lambda m, v: join(m.replace("1", "2", 1), v)),
    ("mask token 01", lambda m, v: join(m.replace("1", "01", 1), v)),
    ("short mask", lambda m, v: join(m[:-2], v)),
    ("other mask", lambda m, v: join(mask_line([3, 4, 19, 48, 60]), v + " 12")),
    ("viseme standard", lambda m, v: join("1" + m[1:], v.replace(" ", " 1 2 30 0 ", 1))),
    ("viseme compact", lambda m, v: join("1" + m[1:], v.replace(" ", " 7 ", 1))),
    ("viseme 2**40", lambda m, v: join("1" + m[1:], v.replace(" ", f" {2**40} 0 0 0 ", 1))),
    ("expression", lambda m, v: join(m[:2] + "1" + m[3:], v.replace(" ", " 1 63 0 0 0 1 ", 1))),
    ("form feed", lambda m, v: join(m, v.replace(" ", "\f", 1))),
    ("non-ASCII", lambda m, v: join(m, v + " é")),
    ("NUL", lambda m, v: join(m, v + "\x00")),
]


@pytest.mark.parametrize(("what", "change"), MIDDLE, ids=[w for w, _ in MIDDLE])
@pytest.mark.parametrize("strict", [False, True], ids=["lenient", "strict"])
def test_something_unusual_in_a_long_file_decodes_the_same_every_way(what, change, strict):
    assert_all_agree(edited(long_text(), 350, change), strict=strict)


@pytest.mark.parametrize(
    "text",
    [
        long_text(),
        long_text().replace("\n", "\r\n"),
        crlf_from(long_text(), 350),
        long_text().replace("\n", "\r"),
        long_text().replace(" ", "\t"),
        long_text(flags=69),
        long_text(header=None),
        long_text(header="2.0 old 10 {n}"),
        long_text()[:-3],  # cut inside the last number
        long_text().rstrip("\n"),
        long_text().replace("2.1 test 25 600", "2.1 test 25 17"),
        fap_text(
            [(n, {3: n}) for n in range(600)],
            viseme={n: [n % 15, 2, 40, 0] for n in range(0, 600, 3)},
        ),
        fap_text([(n, {3: n}) for n in range(600)], expression={n: [n % 7] for n in range(600)}),
        fap_text([(n, {3: n}) for n in range(600)], viseme={5: [201240]}),
    ],
    ids=[
        "standard",
        "CRLF",
        "CRLF from the middle",
        "CR",
        "tabs",
        "69 flags",
        "no header",
        "version 2.0",
        "cut",
        "no final line end",
        "header count",
        "visemes",
        "compact expressions",
        "pre-encoded viseme",
    ],
)
@pytest.mark.parametrize("v20_scaling", [False, True], ids=["", "v20"])
def test_long_variant_files_decode_the_same_every_way(text, v20_scaling):
    assert len(text) > fapstream._engine.KERNEL_MIN_BYTES
    assert_all_agree(text, v20_scaling=v20_scaling)


def test_the_kernel_decodes_a_clean_long_file():
    # Not the line decoder under another name: the frames of a clean file come in blocks.
    from fapstream._engine import Block, decode
    from fapstream._lines import LineDecoder

    data = long_text().encode()
    parts = list(decode([data], LineDecoder("x"), bytes.decode))
    assert sum(isinstance(p, Block) for p in parts) >= 1
    assert sum(len(p.numbers) for p in parts if isinstance(p, Block)) == 600


def test_values_scaled_by_20_round_half_to_even_as_before():
    # The exact integer rule gives numpy's float rounding of value / 20 for every value that fits.
    import numpy as np

    from fapstream._lines import scale_v20

    values = list(range(-2000, 2001)) + [2**31 * 20 - 10, -(2**31) * 20 + 10, 43_000_000_010]
    assert [scale_v20(v) for v in values] == np.round(np.array(values) / 20.0).astype(int).tolist()


BASE = long_text(400)


@pytest.mark.slow
@given(
    st.lists(
        st.tuples(
            st.integers(0, len(BASE)),
            st.integers(0, 4),
            st.sampled_from([" ", "\t", "\n", "\r", "\r\n", "#c\n", "1 ", "-", "0", "99999999999"]),
        ),
        max_size=4,
    )
)
def test_mutated_files_decode_the_same_every_way(edits):
    text = BASE
    for at, remove, insert in edits:
        text = text[:at] + insert + text[at + remove :]
    assert_all_agree(text)


@pytest.mark.slow
def test_iter_frames_memory_does_not_grow_with_the_file(tmp_path):
    import tracemalloc

    def peak(frames: int) -> int:
        path = tmp_path / f"{frames}.fap"
        path.write_text(long_text(frames))
        with kernel_forced():
            tracemalloc.start()
            count = sum(1 for _ in fapstream.iter_frames(path))
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
        assert count == frames
        return peak

    assert peak(40_000) < 1.3 * peak(10_000)


@pytest.mark.parametrize("size", [1, 2, 3, 7, 64])
def test_pieces_are_cut_at_line_ends_and_never_inside_crlf(size):
    from fapstream._source import whole_lines

    data = b"a\r\nb\rc\n\rd\r\r\ne" + b"f" * 100 + b"\r\n\r"
    chunks = list(whole_lines(iter([data[i : i + size] for i in range(0, len(data), size)])))
    assert b"".join(chunks) == data
    for chunk, following in zip(chunks, chunks[1:], strict=False):
        assert chunk.endswith((b"\n", b"\r"))
        assert not (chunk.endswith(b"\r") and following.startswith(b"\n"))


@pytest.mark.parametrize("size", [1, 5, 137])
def test_tiny_pieces_decode_like_the_whole_text(size):
    text = fap_text(BASIC_FRAMES).replace("\n", "\r\n", 3).replace("\n", "\r", 2)
    expected = fapstream.read(text=text)
    with kernel_forced(piece_bytes=size):
        frames = list(fapstream.iter_frames(io.BytesIO(text.encode())))
    assert [f.number for f in frames] == expected.frame_numbers.tolist()
    assert [f.values.tolist() for f in frames] == expected.values.tolist()


BASIC_FRAMES = [(n, {3: 10 * n, 4: -n}) for n in range(6)]


def test_streamed_frames_own_their_arrays():
    with kernel_forced():
        frames = list(fapstream.iter_frames(text=long_text(50)))
    assert all(f.values.base is None and f.viseme.base is None for f in frames)
    assert not frames[0].mask.flags.writeable
    frames[0].values[2] = 12345
    assert frames[1].values[2] != 12345
