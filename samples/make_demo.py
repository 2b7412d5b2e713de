"""Write samples/demo.fap: a small hand-made stream (jaw, lips, blinks, a nod) in the standard form.

python samples/make_demo.py
"""

from pathlib import Path

import numpy as np

import fapstream

FPS = 25
SECONDS = 3


def demo_stream() -> fapstream.FapStream:
    t = np.arange(FPS * SECONDS) / FPS
    values = np.zeros((len(t), 68), np.int32)
    jaw = np.clip(np.sin(2 * np.pi * 1.5 * t), 0, None)
    values[:, fapstream.FAPS["open_jaw"].index] = (400 * jaw).round()
    values[:, fapstream.FAPS["stretch_l_cornerlip_o"].index] = (120 * np.sin(np.pi * t)).round()
    values[:, fapstream.FAPS["stretch_r_cornerlip_o"].index] = (120 * np.sin(np.pi * t)).round()
    blink = np.exp(-(((t - 1.2) / 0.06) ** 2))
    for name in ("close_t_l_eyelid", "close_t_r_eyelid"):
        values[:, fapstream.FAPS[name].index] = (1000 * blink).round()
    values[:, fapstream.FAPS["head_pitch"].index] = (8000 * np.sin(2 * np.pi * 0.5 * t)).round()
    mask = np.zeros_like(values, bool)
    for name in (
        "open_jaw",
        "stretch_l_cornerlip_o",
        "stretch_r_cornerlip_o",
        "close_t_l_eyelid",
        "close_t_r_eyelid",
        "head_pitch",
    ):
        mask[:, fapstream.FAPS[name].index] = True
    return fapstream.FapStream.from_frames(values, mask=mask, fps=FPS, name="demo")


if __name__ == "__main__":
    target = Path(__file__).with_name("demo.fap")
    fapstream.write(demo_stream(), target)
    print(f"wrote {target}")
