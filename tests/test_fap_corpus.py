"""Every real .fap file under ../shared/corpus/fap decodes, and agrees with the file itself."""

import numpy as np
import pytest
from conftest import CORPUS, corpus_files, corpus_path

import fapstream

FILES = corpus_files("fap", "*/*.fap")


def naive_frames(path):
    """An independent, deliberately simple reading: masks and values straight from the lines."""
    lines = [line.split("#")[0].split() for line in path.read_text(encoding="latin-1").splitlines()]
    lines = [tokens for tokens in lines if tokens]
    if not all(t in "01" for t in lines[0]):
        lines = lines[1:]
    return [(lines[i], lines[i + 1]) for i in range(0, len(lines), 2)]


@pytest.mark.skipif(not FILES, reason="shared corpus not present")
@pytest.mark.parametrize("path", FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_corpus_file_decodes_like_the_file_says(path):
    stream = fapstream.read(path)
    frames = naive_frames(path)
    assert len(stream) == len(frames)
    streamed = list(fapstream.iter_frames(path))
    assert len(streamed) == len(frames)
    for row, (mask_tokens, value_tokens) in enumerate(frames):
        mask = np.array([t == "1" for t in mask_tokens[:68]])
        assert np.array_equal(stream.mask[row], mask)
        assert stream.frame_numbers[row] == int(value_tokens[0])
        low = [int(t) for t in value_tokens[1 + mask[0] + mask[1] :]]  # 1-value FAP 1/2 in corpus
        assert stream.values[row, np.flatnonzero(mask[2:]) + 2].tolist() == low
        assert np.array_equal(streamed[row].values, stream.values[row])
    assert fapstream.read(text=fapstream.format_stream(stream)) == stream


def test_header_counts_and_rates_of_known_files():
    xface = fapstream.read(corpus_path("fap", "xface", "anger.fap"))
    assert (len(xface), xface.fps) == (108, 25)
    assert xface.name == r"C:\Users\balci\Work\FACE\exml2fap\files\TempFile"
    assert xface.variant.crlf
    vreng = fapstream.read(corpus_path("fap", "vreng", "S100_fear.fap"))
    assert (len(vreng), vreng.fps) == (14, 10)
    assert vreng.variant.comment_lines == 1


def test_known_values():
    # vreng/joy.fap frame 1: "1 0 0 0 0 0 0 0 0 0 0 0 0 -19 0 -19 -19 0 0" over FAPs 31-38, 51-60
    joy = fapstream.read(corpus_path("fap", "vreng", "joy.fap"))
    assert joy.values[1, [54, 56, 57]].tolist() == [-19, -19, -19]  # FAPs 55, 57, 58
    assert joy.values[1, 50] == 0
    # greta: 69 flags, FAP 1 as one value (viseme 0)
    greta = fapstream.read(corpus_path("fap", "greta", "1-Welcome_1.fap"))
    assert greta.variant.mask_flags == 69
    assert greta.variant.high_level_layout == "compact"
    assert greta.mask[0, 0] and greta.viseme[0, 0] == 0
    # greta-c: comments before the header and between header and first mask
    empty = fapstream.read(corpus_path("fap", "greta-c", "empty.fap"))
    assert len(empty) == 1 and empty.variant.comment_lines == 2 and not empty.mask.any()


def test_corpus_folder_is_where_the_tests_expect_it():
    if not CORPUS.exists():
        pytest.skip("shared corpus not present")
    assert len(FILES) >= 16
