import bz2
import gzip
import io
import re
import warnings

import numpy as np
import pytest
from fapfiles import fap_text, mask_line

import fapstream
from fapstream import FapFormatError, FapFormatWarning, FapStream, _ways

BASIC = [(0, {3: 100, 4: -20}), (1, {3: 200, 4: -40}), (2, {3: 300, 4: -60})]


def both(text: str, **options) -> FapStream:
    """Decode with read() and with iter_frames(), check they agree, return the stream."""
    stream = fapstream.read(text=text, **options)
    frames = list(fapstream.iter_frames(text=text, **options))
    assert [f.number for f in frames] == list(stream.frame_numbers)
    for row, frame in enumerate(frames):
        assert np.array_equal(frame.mask, stream.mask[row])
        assert np.array_equal(frame.values, stream.values[row])
        assert np.array_equal(frame.viseme, stream.viseme[row])
        assert np.array_equal(frame.expression, stream.expression[row])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        slow = _ways.by_lines(text=text, **options)
    assert slow == stream
    assert slow.variant.deviations() == stream.variant.deviations()
    return stream


def test_standard_file():
    stream = both(fap_text(BASIC))
    assert len(stream) == 3 and stream.fps == 25 and stream.name == "test"
    assert stream.values[:, 2].tolist() == [100, 200, 300]
    assert stream.values[:, 3].tolist() == [-20, -40, -60]
    assert stream.mask[0, 2] and stream.mask[0, 3] and not stream.mask[0, 4]
    assert stream.duration == pytest.approx(3 / 25)
    assert stream.variant.deviations() == []
    assert fapstream.read(text=fap_text(BASIC), strict=True) == stream


@pytest.mark.parametrize(
    ("text", "deviation"),
    [
        ("# made by hand\n" + fap_text(BASIC), "comment"),
        (fap_text(BASIC).replace("\n0 1", "\n# between\n0 1", 1), "comment"),
        (fap_text(BASIC).replace("\n", "\n\n", 2), "blank"),
        (fap_text(BASIC, newline="\r\n"), "CRLF"),
        (fap_text(BASIC, newline="\r"), "CR line ends"),
        ("\ufeff" + fap_text(BASIC), "byte-order"),
        (fap_text(BASIC).replace(" ", "\t"), "tab"),
        (fap_text(BASIC, header="2.1 AU Interpolation_1111.fap 25 {n}"), "name"),
        (fap_text(BASIC, flags=69), "69 mask flags"),
        (fap_text(BASIC, header=None), "no header"),
        (fap_text(BASIC, header="2.0 old 25 {n}"), "version 2.0"),
        (fap_text([(n + 1, v) for n, v in BASIC]), "start at 1"),
        (fap_text([(0, BASIC[0][1]), (2, BASIC[1][1]), (3, BASIC[2][1])]), "skipped"),
    ],
)
def test_every_variant_is_read_and_reported_and_strict_rejects_it(text, deviation):
    stream = both(text)
    assert stream.values[:, 2].tolist() == [100, 200, 300]
    assert any(deviation.lower() in d.lower() for d in stream.variant.deviations()), (
        stream.variant.deviations()
    )
    with pytest.raises(FapFormatError):
        fapstream.read(text=text, strict=True)


def test_sequence_name_with_spaces_and_a_windows_path():
    stream = both(fap_text(BASIC, header=r"2.1 C:\Users\me\My Files\take 1 25 {n}"))
    assert stream.name == r"C:\Users\me\My Files\take 1"
    assert stream.fps == 25


def test_headerless_file_gets_default_rate():
    stream = both(fap_text(BASIC, header=None))
    assert stream.fps == 25 and not stream.variant.header


def test_frame_numbers_from_one_and_with_gaps_keep_their_timing():
    stream = both(fap_text([(1, {3: 1}), (2, {3: 2}), (5, {3: 5})]))
    assert stream.frame_numbers.tolist() == [1, 2, 5]
    assert stream.times.tolist() == pytest.approx([0, 0.04, 0.16])
    assert stream.duration == pytest.approx(5 / 25)


def test_high_level_standard_layout():
    text = fap_text(
        [(0, {3: 10}), (1, {3: 20})],
        viseme={0: [10, 1, 40, 0]},
        expression={1: [1, 63, 3, 20, 0, 1]},
    )
    stream = both(text)
    assert stream.variant.high_level_layout == "standard"
    assert stream.viseme[0].tolist() == [10, 1, 40, 0]
    assert stream.expression[1].tolist() == [1, 63, 3, 20, 0, 1]
    assert stream.values[:, 2].tolist() == [10, 20]


def test_high_level_compact_layout_from_token_counts():
    text = fap_text([(0, {3: 10}), (1, {3: 20})], viseme={0: [7], 1: [3]}, expression={1: [4]})
    stream = both(text)
    assert stream.variant.high_level_layout == "compact"
    assert stream.viseme[0].tolist() == [7, 0, 63, 0]  # one value: that viseme at full weight
    assert stream.expression[1].tolist() == [4, 63, 0, 0, 0, 0]
    assert stream.values[:, 2].tolist() == [10, 20]


def test_compact_then_standard_is_an_error_naming_the_deciding_line():
    text = fap_text([(0, {3: 1}), (1, {3: 2})], viseme={0: [7], 1: [7, 0, 63, 0]})
    with pytest.raises(FapFormatError, match="decided at line 3") as caught:
        fapstream.read(text=text)
    assert caught.value.line == 5


def test_xface_pre_encoded_viseme():
    code = (10 * 10000 + 100000) + (2 * 100 + 1000) + (30 + 10)
    stream = both(fap_text([(0, {3: 1})], viseme={0: [code]}))
    assert stream.viseme[0].tolist() == [10, 2, 30, 0]


def test_version_20_scaling_is_an_option():
    text = fap_text([(0, {3: 400}), (1, {3: 410})], header="2.0 v 10 {n}")
    assert both(text).values[:, 2].tolist() == [400, 410]
    scaled = both(text, v20_scaling=True)
    assert scaled.values[:, 2].tolist() == [20, 20]  # 410 / 20 = 20.5 rounds to even
    assert scaled.variant.version_scaled
    # ... and does nothing for a 2.1 file
    assert both(fap_text(BASIC), v20_scaling=True).values[0, 2] == 100


def test_decimal_values_are_rounded_and_reported():
    text = fap_text(BASIC).replace("\n0 100 -20\n", "\n0 100.4 -20.6\n")
    stream = fapstream.read(text=text)
    assert stream.values[0, 2:4].tolist() == [100, -21]
    assert stream.variant.decimal_values
    with pytest.raises(FapFormatError, match="decimal"):
        fapstream.read(text=text, strict=True)


def test_header_frame_count_mismatch_warns_and_is_an_error_when_strict():
    text = fap_text(BASIC, header="2.1 test 25 7")
    with pytest.warns(FapFormatWarning, match="header says 7 frames, the file has 3"):
        stream = fapstream.read(text=text)
    assert len(stream) == 3
    with pytest.raises(FapFormatError, match="header says 7"):
        fapstream.read(text=text, strict=True)
    with pytest.warns(FapFormatWarning):
        list(fapstream.iter_frames(text=text))


def test_header_count_may_be_the_span_of_frame_numbers():
    text = fap_text([(0, {3: 1}), (2, {3: 2})], header="2.1 test 25 3")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(fapstream.read(text=text)) == 2


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        (fap_text(BASIC).replace("0 100 -20", "0 1OO -20"), 3, "whole number"),
        (fap_text(BASIC).replace("0 100 -20", "0 100"), 3, "expected 3 values"),
        (fap_text(BASIC).replace("0 100 -20", "0 100 -20 7"), 3, "found 4"),
        (
            fap_text(BASIC).replace(mask_line([3, 4]), mask_line([3, 4]).replace("1", "2", 1), 1),
            2,
            "0 or 1",
        ),
        (fap_text(BASIC).replace(mask_line([3, 4]), mask_line([3, 4])[:-2], 1), 2, "68 flags"),
        (fap_text(BASIC, header="2.1 test 0 {n}"), 1, "frame rate"),
        (fap_text(BASIC, header="2.1 test -25 {n}"), 1, "frame rate"),
        (fap_text(BASIC, header="2.1 test fast {n}"), 1, "frame rate"),
        (fap_text(BASIC, header="2.1 test 25 many"), 1, "number of frames"),
        (fap_text(BASIC, header="two test 25 {n}"), 1, "version"),
        (fap_text(BASIC, header="2.1 25"), 1, "header"),
        (fap_text([(0, {3: 1})], viseme={0: [15, 0, 0, 0]}), 3, "viseme_select1"),
        (fap_text([(0, {3: 1})], viseme={0: [1, 2, 64, 0]}), 3, "viseme_blend"),
        (fap_text([(0, {3: 1})], expression={0: [7, 1, 0, 0, 0, 0]}), 3, "expression_select1"),
        (fap_text([(0, {3: 1})], expression={0: [1, 64, 0, 0, 0, 0]}), 3, "intensity1"),
        (fap_text(BASIC).rsplit("\n", 2)[0] + "\n", 6, "truncated"),
        (fap_text([(0, {3: 1}), (0, {3: 2})]), 5, "does not follow"),
        (fap_text(BASIC).replace("0 100 -20", "0 100 - 20"), 3, "found 4"),
        (fap_text(BASIC).replace("0 100 -20", "0 100 -+20"), 3, "whole number"),
        (fap_text(BASIC).replace("0 100 -20", "0 99999999999 -20"), 3, "32 bits"),
        # Numbers too big for their field: each the decoder's own error (issue 23), not Python's
        # OverflowError or its 4,300-digit ValueError.
        (fap_text([(0, {3: 1})], viseme={0: [2**40, 0, 0, 0]}), 3, "viseme_select1"),
        (fap_text([(0, {3: 1})], viseme={0: [1, 2, 2**63 - 1, 0]}), 3, "viseme_blend"),
        (fap_text([(0, {3: 1})], viseme={0: [2**40]}), 3, "viseme_select1"),
        (fap_text([(0, {3: 1})], expression={0: [1, 2**40, 0, 0, 0, 0]}), 3, "intensity1"),
        (fap_text([(0, {3: 1})], expression={0: [-(2**40)]}), 3, "expression_select1"),
        (fap_text([(0, {3: 1})], expression={0: ["9" * 5000]}), 3, "fit in 32 bits"),
        (fap_text(BASIC).replace("0 100 -20", "0 " + "9" * 400 + ".5 -20"), 3, "32 bits"),
        (fap_text(BASIC).replace("0 100 -20", "0 " + "9" * 5000 + " -20"), 3, "32 bits"),
        (fap_text(BASIC, header="2.1 test 25 " + "9" * 5000), 1, "number of frames"),
        (fap_text(BASIC, header="2.1 test 25 " + str(2**63)), 1, "number of frames"),
        (fap_text([(2**64, {3: 1})]), 3, "frame number"),
        (fap_text([(2**63, {3: 1})]), 3, "frame number"),
        (fap_text([("9" * 5000, {3: 1})]), 3, "frame number"),
        (fap_text([(-1, {3: 1})]), 3, "frame number"),
        ("", None, "empty"),
        ("# nothing here\n\n", None, "empty"),
    ],
)
def test_bad_input_names_file_line_and_what_was_expected(text, line, words):
    for decode in (
        lambda: fapstream.read(text=text),
        lambda: list(fapstream.iter_frames(text=text)),
    ):
        with pytest.raises(FapFormatError) as caught:
            decode()
        error = caught.value
        assert isinstance(error, ValueError)
        assert error.filename == "<text>" and error.line == line, str(error)
        assert words in str(error), str(error)


def test_error_message_names_the_file(tmp_path):
    path = tmp_path / "broken.fap"
    path.write_text(fap_text(BASIC).replace("0 100 -20", "0 x -20"))
    with pytest.raises(FapFormatError, match=r"broken\.fap:3: value 1: expected a whole number"):
        fapstream.read(path)
    with pytest.raises(FapFormatError, match="cannot read"):
        fapstream.read(tmp_path / "missing.fap")


def test_sources_path_text_file_binary_file(tmp_path):
    text = fap_text(BASIC)
    path = tmp_path / "a.fap"
    path.write_text(text)
    expected = fapstream.read(text=text)
    assert fapstream.read(path) == expected
    assert fapstream.read(str(path)) == expected
    assert fapstream.read(io.StringIO(text)) == expected
    assert fapstream.read(io.BytesIO(text.encode())) == expected
    with open(path) as handle:
        assert len(list(fapstream.iter_frames(handle))) == 3
    with open(path, "rb") as handle:
        assert len(list(fapstream.iter_frames(handle))) == 3
    with pytest.raises(TypeError):
        fapstream.read()


def test_iter_frames_knows_the_header_before_the_first_frame(tmp_path):
    path = tmp_path / "a.fap"
    path.write_text(fap_text(BASIC, header="2.1 hello 10 {n}"))
    with fapstream.iter_frames(path) as reader:
        assert reader.header.name == "hello" and reader.fps == 10
        first = next(iter(reader))
        assert first.number == 0


def test_hold_rule():
    text = fap_text([(0, {3: 100}), (1, {4: 5}), (2, {3: 300})])
    stream = both(text)
    held = stream.held()
    assert held.values[:, 2].tolist() == [100, 100, 300]  # FAP 3 held through frame 1
    assert held.values[:, 3].tolist() == [0, 5, 5]  # FAP 4 is 0 before it is first sent
    assert stream.values[1, 2] == 0  # raw arrays keep what was transmitted
    assert not held.values.flags.writeable
    holder = fapstream.Holder()
    rows = [holder.update(frame).values.copy() for frame in fapstream.iter_frames(text=text)]
    assert np.array_equal(np.array(rows), held.values)


def test_slices_by_frame_and_by_time_start_in_the_held_state():
    stream = fapstream.read(text=fap_text([(0, {3: 100}), (1, {4: 5}), (2, {3: 300}), (3, {4: 7})]))
    tail = stream[1:]
    assert len(tail) == 3 and tail.frame_numbers.tolist() == [0, 1, 2]
    assert np.array_equal(tail.held().values, stream.held().values[1:])
    assert tail.mask[0, 2]  # FAP 3 carried into the first frame
    middle = stream.between(0.04, 0.12)
    assert len(middle) == 2
    assert np.array_equal(middle.held().values, stream.held().values[1:3])
    assert len(stream.between(10)) == 0
    with pytest.raises(TypeError):
        stream[0]


def test_from_frames():
    values = np.zeros((4, 66), np.int32)
    values[:, 0] = [0, 100, 200, 300]
    stream = FapStream.from_frames(values, fps=30)
    assert stream.mask[:, 2:].all() and not stream.mask[:, :2].any()
    assert stream.values[:, 2].tolist() == [0, 100, 200, 300]
    assert stream.duration == pytest.approx(4 / 30)
    assert stream.name == "untitled"
    viseme = np.array([[1, 2, 30, 0]] * 4)
    assert FapStream.from_frames(values, viseme=viseme).mask[:, 0].all()
    with pytest.raises(ValueError, match=r"\(N, 68\) or \(N, 66\)"):
        FapStream.from_frames(np.zeros((4, 10)))
    with pytest.raises(ValueError, match="viseme select1 must be in 0..14"):
        FapStream.from_frames(values, viseme=np.array([[20, 0, 0, 0]] * 4))
    with pytest.raises(ValueError, match="fps"):
        FapStream.from_frames(values, fps=0)
    with pytest.raises(ValueError, match="whole numbers"):
        FapStream.from_frames(values + 0.5)


def test_largest_frame_number_is_read_and_its_duration_does_not_wrap():
    stream = both(fap_text([(0, {3: 1}), (2**63 - 1, {3: 2})], header="2.1 x 25 2"))
    assert stream.frame_numbers.tolist() == [0, 2**63 - 1]
    assert stream.duration == pytest.approx(2**63 / 25)


def test_cr_line_ends_read_like_lf_and_are_named_so():
    stream = both(fap_text(BASIC, newline="\r"))
    assert stream == fapstream.read(text=fap_text(BASIC))
    assert stream.variant.cr and not stream.variant.crlf
    assert "CR line ends (old Mac)" in stream.variant.deviations()
    assert not any("CRLF" in d for d in stream.variant.deviations())
    mixed = both(fap_text(BASIC).replace("\n", "\r", 3).replace("\n", "\r\n", 2))
    assert mixed == stream and mixed.variant.cr and mixed.variant.crlf


def test_validate_reports_a_count_error_once():
    text = fap_text(BASIC).replace("0 100 -20", "0 100 -20 7")
    problems = [p for p in fapstream.validate(text=text) if p.severity == "error"]
    assert [(p.line, p.message) for p in problems] == [
        (3, "expected 3 values (frame number + masked FAPs), found 4")
    ]


def test_a_file_cut_inside_its_last_number_warns():
    text = fap_text(BASIC)[:-2]  # "2 300 -6": the last value was -60
    with pytest.warns(FapFormatWarning, match=r"<text>:7: the file ends inside a number"):
        stream = fapstream.read(text=text)
    assert stream.values[2, 3] == -6
    with pytest.warns(FapFormatWarning, match="ends inside a number"):
        list(fapstream.iter_frames(text=text))
    assert any("ends inside a number" in str(p) for p in fapstream.validate(text=text))
    with pytest.raises(FapFormatError, match="ends inside a number"):
        fapstream.read(text=text, strict=True)
    # A last line ended properly, or ending in a comment, is not suspect.
    for fine in (fap_text(BASIC), fap_text(BASIC).rstrip("\n") + " # done"):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            fapstream.read(text=fine)


@pytest.mark.parametrize(
    ("data", "words"),
    [
        (fap_text(BASIC).encode("utf-16"), "UTF-16 text: save it as UTF-8"),  # with a BOM
        (fap_text(BASIC).encode("utf-16-le"), "UTF-16 text: save it as UTF-8"),
        (fap_text(BASIC).encode("utf-16-be"), "UTF-16 text: save it as UTF-8"),
        (fap_text(BASIC).encode("utf-32"), "UTF-32 text: save it as UTF-8"),
        (gzip.compress(fap_text(BASIC).encode()), "compressed (gzip) file"),
        (bz2.compress(fap_text(BASIC).encode()), "compressed (bzip2) file"),
    ],
    ids=["utf-16", "utf-16-le", "utf-16-be", "utf-32", "gzip", "bzip2"],
)
def test_files_that_are_not_utf8_text_are_named_for_what_they_are(tmp_path, data, words):
    path = tmp_path / "stream.fap"
    path.write_bytes(data)
    for decode in (
        lambda: fapstream.read(path),
        lambda: list(fapstream.iter_frames(path)),
        lambda: fapstream.read(io.BytesIO(data)),
        lambda: list(fapstream.iter_frames(io.BytesIO(data))),
    ):
        with pytest.raises(FapFormatError, match=re.escape(words)):
            decode()
    with pytest.raises(FapFormatError, match=re.escape(f"stream.fap: {words}")):
        fapstream.read(path)
    assert [p.message for p in fapstream.validate(path)] == [words + _advice(words)]


def _advice(words: str) -> str:
    return ": decompress it first" if words.startswith("compressed") else ""


def test_standard_form_plays_the_same_and_validates_strictly():
    stream = both(fap_text([(3, {3: 1}), (6, {3: 2})], header="2.0 a  b\tc 10 {n}"))
    standard = fapstream.standard_form(stream)
    assert standard.frame_numbers.tolist() == [0, 1, 2, 3]
    assert standard.name == "a_b_c" and standard.version == "2.1"
    assert standard.held().values[:, 2].tolist() == [1, 1, 1, 2]
    assert standard.duration == stream.duration
    assert fapstream.validate(text=fapstream.format_stream(standard), strict=True) == []
    empty = fapstream.standard_form(fapstream.read(text="2.1 x 25 0\n"))
    assert len(empty) == 0 and fapstream.format_stream(empty) == "2.1 x 25 0\n"


def test_write_refuses_a_name_that_would_start_a_comment(tmp_path):
    stream = FapStream.from_frames(np.zeros((1, 66)), name="take #2")
    with pytest.raises(ValueError, match="'#' would start a comment"):
        fapstream.write(stream, tmp_path / "out.fap")
    assert not list(tmp_path.iterdir())
    assert fapstream.standard_form(stream).name == "take_2"


def test_leading_zeros_do_not_count_towards_any_limit():
    # 5,001 digits, one of them significant: a small number, though over Python's digit limit
    zeros = "0" * 5000
    text = fap_text(BASIC, header="2.1 test 25 " + zeros + "3")
    text = text.replace("0 100 -20", f"{zeros}0 {zeros}100 -{zeros}20")
    stream = both(text)
    assert stream.values[0, 2:4].tolist() == [100, -20] and len(stream) == 3
