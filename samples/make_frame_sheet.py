"""Frames of the README's main command, and of a real stream, as the player draws them.

    python samples/make_frame_sheet.py [--model samples/makehuman/face.afm --out docs/makehuman]

Writes docs/frame.png (frame 15 of `afmplay samples/face.afm samples/speech.fap`, as the README's
main command renders it), docs/frames-speech.png (24 frames of that video, evenly spread) and,
when the shared corpus is present, docs/frames-corpus.png (12 frames of an Xface stream). The
frames come from `afmplay --frames-dir`, so they are the video's own. With ``--model``, the same
of another model, into ``--out``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

from PIL import Image, ImageDraw

ROOT = Path(__file__).resolve().parent.parent
CORPUS_STREAM = ROOT.parent / "shared" / "corpus" / "fap" / "xface" / "joy.fap"
README_FRAME = 15  # 0.6 s: "Hello", the mouth open
TILE = (320, 240)


def frames_of(model: Path, stream: Path, folder: Path) -> list[Path]:
    command = ["afmplay", str(model), str(stream), "--frames-dir"]
    subprocess.run([*command, str(folder)], check=True, stdout=subprocess.DEVNULL)
    return sorted(folder.glob("*.png"))


def sheet(frames: list[Path], count: int, columns: int, fps: float) -> Image.Image:
    """``count`` frames spread evenly over ``frames``, each labelled with its time."""
    chosen = [frames[round(i * (len(frames) - 1) / max(count - 1, 1))] for i in range(count)]
    rows = -(-len(chosen) // columns)
    out = Image.new("RGB", (columns * TILE[0], rows * TILE[1]), (40, 40, 40))
    for k, path in enumerate(chosen):
        # crop to the face's middle half before scaling: the features are what is looked at
        image = Image.open(path).convert("RGB")
        w, h = image.size
        tile = image.crop((w // 4, h // 8, 3 * w // 4, h // 8 + h * 3 // 4)).resize(TILE)
        number = int(path.stem.split("_")[-1])
        ImageDraw.Draw(tile).text((4, 4), f"{number / fps:.2f} s", fill=(255, 255, 255))
        out.paste(tile, ((k % columns) * TILE[0], (k // columns) * TILE[1]))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", type=Path, default=ROOT / "samples" / "face.afm")
    parser.add_argument("--out", type=Path, default=ROOT / "docs", help="folder of the pictures")
    args = parser.parse_args()
    name = lambda stem: args.out / f"{stem}.png"  # noqa: E731
    with tempfile.TemporaryDirectory() as scratch:
        speech = frames_of(args.model, ROOT / "samples" / "speech.fap", Path(scratch) / "speech")
        Image.open(speech[README_FRAME]).save(name("frame"), optimize=True)
        sheet(speech, 24, 6, 25.0).quantize(256).save(name("frames-speech"), optimize=True)
        print(f"wrote {name('frame')} and {name('frames-speech')}")
        if CORPUS_STREAM.exists():
            corpus = frames_of(args.model, CORPUS_STREAM, Path(scratch) / "corpus")
            sheet(corpus, 12, 6, 25.0).quantize(256).save(name("frames-corpus"), optimize=True)
            print(f"wrote {name('frames-corpus')}")
        else:
            print(f"no {CORPUS_STREAM}: {name('frames-corpus')} left as it is", file=sys.stderr)


if __name__ == "__main__":
    main()
