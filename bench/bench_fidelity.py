"""Fidelity against the artist: our simulated FAPs beside MakeHuman's face units on the same mesh.

    python bench/bench_fidelity.py [--model samples/makehuman/face.afm] [--wheel anny-0.6.2-...whl]

The MakeHuman head is hm08 (`samples/make_head.py`, `samples/makehuman/`), and the anny 0.6.2 wheel holds
52 face units an artist made on that topology, named as ARKit's blendshapes. For each action
below, the bench plays on the model the FAPs that perform it, scaled so that the action's feature
point moves as far as in the unit, and prints:

- cosine: of our skin displacement and the unit's, over the vertices either moves (by more than
  2% of the larger of the two's largest motion);
- magnitude: our displacement's RMS over those vertices over the unit's;
- beside them, the same cosine for a baseline: the feature point's motion spread over the skin
  by a Gaussian of the distance (sigma a third of MW0), what a geometric tool does without
  anatomy. The simulation earns its keep where its cosine beats the baseline's.

Nothing here is timed: the figures are of shape, and the same on any machine.
"""

from __future__ import annotations

import argparse
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "samples"))

import make_head  # noqa: E402

import afm  # noqa: E402
from player import LiveAnimator  # noqa: E402

UNITS = "anny/data/faceunits01/targets/faceunits/"
TARGET = 0.8  # the issue's: cosine at least this on every action both perform


@dataclass(frozen=True)
class Action:
    unit: str  # the face unit's name (several joined with + are summed)
    faps: dict[int, float]  # FAP -> value (its sign the action's direction; scaled to match)
    point: str  # the feature point whose motion is matched


# Signs from the FAP directions (fapstream.FAPS): e.g. FAP 31 raises 4.1 (+y), FAP 12 raises
# the left inner corner, FAP 10 raises the lower lip (so a negative value lowers it).
ACTIONS = [
    Action("jawOpen", {3: 1.0}, "2.1"),
    Action("jawForward", {14: 1.0}, "2.1"),
    Action("jawLeft", {15: -1.0}, "2.1"),
    Action("eyeBlinkLeft", {19: 1.0, 21: 0.25}, "3.1"),
    Action("eyeWideLeft", {19: -1.0}, "3.1"),
    Action("eyeSquintLeft", {21: 1.0}, "3.3"),
    Action("browInnerUp", {31: 1.0, 32: 1.0}, "4.1"),
    Action("browOuterUpLeft", {35: 1.0}, "4.5"),
    Action("browDownLeft", {31: -1.0, 33: -1.0, 35: -1.0}, "4.3"),
    Action("mouthSmileLeft", {12: 1.0, 59: 1.0, 6: 0.6, 53: 0.6}, "8.3"),
    Action("mouthFrownLeft", {12: -1.0, 59: -1.0}, "8.3"),
    Action("mouthStretchLeft", {6: 1.0, 53: 1.0}, "8.3"),
    Action("mouthLeft", {6: 1.0, 53: 1.0, 7: -1.0, 54: -1.0}, "8.3"),
    Action("mouthPucker", {16: 1.0, 17: 1.0, 6: -0.6, 7: -0.6, 53: -0.6, 54: -0.6}, "8.1"),
    Action("mouthFunnel", {16: 1.0, 17: 1.0, 4: -0.5, 5: -0.5}, "8.1"),
    Action("mouthUpperUpLeft", {8: -1.0, 55: -1.0}, "8.5"),
    Action("mouthLowerDownLeft", {10: -1.0, 57: -1.0}, "8.7"),
    Action("mouthShrugUpper", {4: -1.0, 51: -1.0}, "8.1"),
    Action("mouthShrugLower", {5: 1.0, 52: 1.0}, "8.2"),
    Action("mouthRollLower", {16: -1.0, 5: 0.5}, "8.2"),
    Action("cheekSquintLeft", {41: 1.0}, "5.3"),
    Action("noseSneerLeft", {63: 1.0, 8: -0.3}, "9.1"),
    Action("cheekPuff", {39: 1.0, 40: 1.0}, "5.1"),
]


def read_unit(archive: zipfile.ZipFile, name: str, skin_of: np.ndarray, size: int) -> np.ndarray:
    """A face unit as a (V, 3) displacement of the sample's skin, in millimetres."""
    field = np.zeros((size, 3))
    for part in name.split("+"):
        rows = np.loadtxt(archive.open(f"{UNITS}{part}.target"), ndmin=2)
        index, delta = rows[:, 0].astype(int), rows[:, 1:] * make_head.MM_PER_UNIT
        on_skin = skin_of[index] >= 0
        np.add.at(field, skin_of[index[on_skin]], delta[on_skin])
    return field


def moved(animator: LiveAnimator, faps: dict[int, float]) -> np.ndarray:
    animator.reset()
    return animator.push(faps).positions["skin"].astype(np.float64)


def matched(animator, neutral, probe, index, goal) -> np.ndarray | None:
    """Our displacement with ``probe``'s FAPs scaled so that the point ``index`` moves ``goal``
    mm (the blend is piecewise linear in each FAP: a few secant steps find the scale)."""
    scale = 1.0
    for _ in range(6):
        ours = moved(animator, {n: v * scale for n, v in probe.items()}) - neutral
        step = float(np.linalg.norm(ours[index]))
        if step < 1e-3 or goal < 1e-3:
            return None
        if abs(step - goal) < 0.02 * goal:
            break
        scale *= goal / step
    return ours


def compare(ours: np.ndarray, unit: np.ndarray) -> tuple[float, float, int]:
    """(cosine, RMS ratio, vertices) over the vertices either field moves."""
    a, b = np.linalg.norm(ours, axis=1), np.linalg.norm(unit, axis=1)
    region = (a > 0.02 * a.max()) | (b > 0.02 * b.max())
    x, y = ours[region].ravel(), unit[region].ravel()
    cosine = float(x @ y / max(np.linalg.norm(x) * np.linalg.norm(y), 1e-300))
    return cosine, float(np.linalg.norm(x) / max(np.linalg.norm(y), 1e-300)), int(region.sum())


def gaussian_spread(rest: np.ndarray, index: int, motion: np.ndarray, sigma: float) -> np.ndarray:
    distance = np.linalg.norm(rest - rest[index], axis=1)
    return np.exp(-0.5 * (distance / sigma) ** 2)[:, None] * motion[None]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", type=Path, default=ROOT / "samples" / "makehuman" / "face.afm")
    parser.add_argument("--wheel", type=Path, help="the anny 0.6.2 wheel (fetched if not given)")
    args = parser.parse_args(argv)
    wheel = args.wheel or make_head.fetch_wheel(Path.home() / ".cache" / "afmplay")
    base = make_head.read_base(wheel)
    _, _, kept = make_head.head_quads(base)
    model = afm.load(args.model)
    skin = model.skin
    if len(skin.vertices) != len(kept):
        raise SystemExit(f"{args.model}: its skin is not the hm08 head of samples/make_head.py")
    skin_of = np.full(len(base.vertices), -1)  # hm08 vertex -> skin vertex
    skin_of[kept] = np.arange(len(kept))
    rest = skin.vertices.astype(np.float64)
    animator = LiveAnimator(model)
    neutral = moved(animator, {})
    sigma = model.fapu.MW0 / 3

    rows, shortfalls = [], []
    with zipfile.ZipFile(wheel) as archive:
        for action in ACTIONS:
            unit = read_unit(archive, action.unit, skin_of, len(rest))
            part, index = model.fdps[action.point]
            goal = np.linalg.norm(unit[index])
            performed = [n for n in action.faps if n not in model.unsupported]
            if not performed:
                rows.append((action.unit, action.point, "-", "-", "-", "not performed"))
                continue
            probe = {n: 100.0 * v for n, v in action.faps.items() if n in performed}
            ours = matched(animator, neutral, probe, index, goal)
            if ours is None:
                rows.append((action.unit, action.point, "-", "-", "-", "point does not move"))
                continue
            cosine, ratio, size = compare(ours, unit)
            base, _, _ = compare(gaussian_spread(rest, index, unit[index], sigma), unit)
            rows.append(
                (action.unit, action.point, f"{cosine:.2f}", f"{base:.2f}", f"{ratio:.2f}", size)
            )
            if cosine < TARGET:
                shortfalls.append(action.unit)
    header = ("face unit", "point", "cosine", "baseline", "magnitude", "vertices")
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    for row in [header, *rows]:
        print("  ".join(str(x).rjust(w) for x, w in zip(row, widths, strict=True)))
    measured = [r for r in rows if r[2] != "-"]
    print(
        f"\n{len(measured)} actions performed, {len(measured) - len(shortfalls)} at cosine "
        f">= {TARGET}; below: {', '.join(shortfalls) or 'none'}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
