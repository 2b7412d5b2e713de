"""glTF export: the sample model with a 60-second stream baked, beside the player's own work on
the same stream measured in the same run.

    python bench/bench_gltf.py [--seconds 60]

The stream is the sample speech repeated to the length asked. Prints the time of
`player.gltf_export.export_glb` without and with the animation, the size of the .glb, and, as the
baseline, the time the player takes to pose every frame of the stream (`Animator.batch`, no
rendering): the export computes the same weights and maps, then writes them.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from _common import best_time, print_table

import afm
import fapstream
from player import Animator, Rig
from player.gltf_export import export_glb

ROOT = Path(__file__).resolve().parents[1]


def long_stream(seconds: float) -> fapstream.FapStream:
    speech = fapstream.read(ROOT / "samples" / "speech.fap")
    copies = int(np.ceil(seconds * speech.fps / len(speech)))
    n = int(round(seconds * speech.fps))
    values = np.tile(speech.values, (copies, 1))[:n]
    mask = np.tile(speech.mask, (copies, 1))[:n]
    viseme = np.tile(speech.viseme, (copies, 1))[:n]
    return fapstream.FapStream.from_frames(values, mask=mask, fps=speech.fps, viseme=viseme)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    args = parser.parse_args()
    model = afm.load(ROOT / "samples" / "face.afm")
    stream = long_stream(args.seconds)
    with tempfile.TemporaryDirectory() as folder:
        still, animated = Path(folder) / "face.glb", Path(folder) / "talk.glb"
        bare = best_time(lambda: export_glb(model, still))
        full = best_time(lambda: export_glb(model, animated, stream=stream))
        sizes = still.stat().st_size, animated.stat().st_size
    rig = Rig(model)
    posing = best_time(lambda: Animator(rig, stream).batch())
    print_table(
        f"glTF export of the sample model ({len(model.skin)} skin vertices), "
        f"{len(stream)} frames ({args.seconds:g} s)",
        ("what", "seconds", ".glb MB", "vs posing every frame"),
        [
            ("model alone", f"{bare:.2f}", f"{sizes[0] / 1e6:.1f}", f"{bare / posing:.2f}"),
            ("with the stream", f"{full:.2f}", f"{sizes[1] / 1e6:.1f}", f"{full / posing:.2f}"),
            ("baseline: Animator.batch", f"{posing:.2f}", "", "1.00"),
        ],
    )


if __name__ == "__main__":
    main()
