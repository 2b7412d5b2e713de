"""Property tests: write/read round trips, and no input makes the decoder do anything but succeed
or raise FapFormatError."""

import contextlib
import io
import warnings

import numpy as np
import pytest
from fapfiles import fap_text
from hypothesis import given
from hypothesis import strategies as st

import fapstream
from fapstream import FapFormatError, FapStream, _ways


@st.composite
def streams(draw) -> FapStream:
    n = draw(st.integers(0, 12))
    values = draw(
        st.lists(
            st.lists(st.integers(-(2**31), 2**31 - 1), min_size=68, max_size=68),
            min_size=n,
            max_size=n,
        )
    )
    masks = draw(
        st.lists(st.lists(st.booleans(), min_size=68, max_size=68), min_size=n, max_size=n)
    )
    visemes = draw(
        st.lists(
            st.tuples(
                st.integers(0, 14), st.integers(0, 14), st.integers(0, 63), st.integers(0, 1)
            ),
            min_size=n,
            max_size=n,
        )
    )
    expressions = draw(
        st.lists(
            st.tuples(
                st.integers(0, 6),
                st.integers(0, 63),
                st.integers(0, 6),
                st.integers(0, 63),
                st.integers(0, 1),
                st.integers(0, 1),
            ),
            min_size=n,
            max_size=n,
        )
    )
    gaps = draw(st.lists(st.integers(1, 3), min_size=n, max_size=n))
    name = draw(st.text(st.characters(blacklist_categories=("Cs", "Cc", "Zl", "Zp")), max_size=20))
    fps = draw(st.one_of(st.integers(1, 120).map(float), st.floats(0.5, 240, allow_nan=False)))
    shape = (n, 68)
    return FapStream(
        frame_numbers=np.cumsum(gaps) - (gaps[0] if n else 0),
        mask=np.array(masks, bool).reshape(shape),
        values=np.array(values, np.int64).reshape(shape),
        viseme=np.array(visemes, np.int64).reshape(n, 4),
        expression=np.array(expressions, np.int64).reshape(n, 6),
        fps=fps,
        name=name.replace("#", ""),  # '#' starts a comment in the format
    )


@pytest.mark.slow
@given(streams())
def test_write_then_read_gives_back_the_stream(stream):
    text = fapstream.format_stream(stream)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        again = fapstream.read(text=text)
        streamed = list(fapstream.iter_frames(text=text))
    assert again == stream
    assert len(streamed) == len(stream)
    if stream.frame_numbers.tolist() == list(range(len(stream))) and stream.name.count(" ") == 0:
        assert fapstream.validate(text=text, strict=True) == [] or all(
            p.severity == "note" for p in fapstream.validate(text=text, strict=True)
        )


BASE = fap_text(
    [(0, {3: 100, 4: -20, 48: 5000}), (1, {3: 200}), (2, {3: 300, 31: 12})],
    viseme={0: [1, 2, 30, 0]},
    expression={2: [1, 63, 0, 0, 0, 0]},
)


def _decode_everything(text: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for decode in (
            lambda: fapstream.read(text=text),
            lambda: list(fapstream.iter_frames(text=text)),
            lambda: fapstream.read(text=text, strict=True),
        ):
            with contextlib.suppress(FapFormatError):
                decode()
        fapstream.validate(text=text)  # never raises


@given(
    st.lists(
        st.tuples(
            st.integers(0, len(BASE)),
            st.integers(0, 4),
            st.text(alphabet=" \t\r\n#01-+.9xé\ufeff\x00", max_size=4),
        ),
        max_size=6,
    ),
    st.integers(0, len(BASE)),
)
def test_mutated_and_truncated_files_fail_only_with_fap_format_error(edits, cut):
    text = BASE[:cut] if cut < len(BASE) // 3 else BASE
    for at, remove, insert in edits:
        text = text[:at] + insert + text[at + remove :]
    _decode_everything(text)


@given(st.binary(max_size=300))
def test_arbitrary_bytes_fail_only_with_fap_format_error(data):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for strict in (False, True):
            with contextlib.suppress(FapFormatError):
                fapstream.read(io.BytesIO(data), strict=strict)


@given(
    st.lists(
        st.tuples(
            st.integers(0, len(BASE)),
            st.integers(0, 3),
            st.sampled_from([" ", "\t", "\n", "#c\n", "\r", "1 ", "-"]),
        ),
        max_size=4,
    )
)
def test_fast_reader_and_line_decoder_agree(edits):
    text = BASE
    for at, remove, insert in edits:
        text = text[:at] + insert + text[at + remove :]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            whole = fapstream.read(text=text)
        except FapFormatError as error:
            whole = error
        try:
            slow = _ways.by_lines(text=text)
        except FapFormatError as error:
            slow = error
    if isinstance(whole, FapFormatError) or isinstance(slow, FapFormatError):
        assert str(whole) == str(slow)
    else:
        assert whole == slow
        assert whole.variant.deviations() == slow.variant.deviations()
