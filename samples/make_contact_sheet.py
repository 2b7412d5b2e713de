"""Render every target of an AFM into one contact sheet, and summarise its build report.

    python samples/make_contact_sheet.py samples/face.afm docs/face-build.json docs/

Writes docs/contact-sheet.png (one tile per low-level key at its reference value, per viseme
and per expression, each labelled by the report) and docs/build-report.md (the report's table).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from PIL import Image

import afm
import fapstream
from player import Animator, Renderer
from player.cameras import Camera

TILE = (200, 200)


def poses(model: afm.AnimatableFaceModel):
    """(label, pose) for every target: each key at its reference value, visemes, expressions."""
    live = Animator.live(model)
    for number, keys in sorted(model.fap_targets.items()):
        for key in keys:
            live.reset()
            yield (
                f"{number} {fapstream.FAPS[number].name} {key.reference:+g}",
                live.push({number: key.reference}),
            )
    live.reset()
    for number in sorted(model.visemes):
        yield f"viseme {fapstream.VISEMES[number].name}", live.push({}, viseme=(number, 0, 63, 0))
    live.reset()
    for number in sorted(model.expressions):
        name = fapstream.EXPRESSIONS[number].name
        yield f"expression {name}", live.push({}, expression=(number, 63, 0, 0, 0, 0))


def face_camera(model: afm.AnimatableFaceModel) -> Camera:
    """A three-quarter view close on the features that move: brows, eyes, nose, mouth, chin."""
    points = np.array(
        [
            model.parts[p].vertices[i]
            for name, (p, i) in model.fdps.items()
            if name.split(".")[0] in ("2", "3", "4", "8", "9")
        ],
        dtype=np.float64,
    )
    centre = (points.min(axis=0) + points.max(axis=0)) / 2
    size = float(np.ptp(points, axis=0).max())
    direction = np.array([0.5, 0.0, 1.0]) / np.hypot(0.5, 1.0)
    return Camera(tuple(centre + 2.8 * size * direction), tuple(centre), view_angle=30.0)


def sheet(model: afm.AnimatableFaceModel, columns: int = 10) -> np.ndarray:
    """The tiles in rows of ``columns``, each labelled with its target (pillow comes with pyvista)."""
    from PIL import ImageDraw

    labelled = []
    with Renderer(model, size=TILE, camera=face_camera(model), anti_aliasing="fxaa") as renderer:
        for label, pose in poses(model):
            tile = Image.fromarray(renderer.render(pose))
            ImageDraw.Draw(tile).text((4, 4), label, fill=(255, 255, 255))
            labelled.append(np.asarray(tile))
    rows = -(-len(labelled) // columns)
    height, width = TILE[1], TILE[0]
    out = np.full((rows * height, columns * width, 3), 40, np.uint8)
    for k, tile in enumerate(labelled):
        r, c = divmod(k, columns)
        out[r * height : (r + 1) * height, c * width : (c + 1) * width] = tile
    return out


def report_markdown(report: dict) -> str:
    built = [k for k in report["keys"] if k["supported"]]
    lines = [
        "# Build report of the sample head",
        "",
        f"`afm build samples/head.obj samples/head.fdp` on {report['vertices']} skin vertices: "
        f"TB {report['tb_seconds']:.2f} s (building the anatomy), TAFM {report['tafm_seconds']:.1f} s "
        "(all targets).",
        "",
        f"{len(built)} keys built for {len({k['fap'] for k in built})} low-level FAPs, "
        f"{len(report['keys']) - len(built)} directions not performed, "
        f"{len(report['unsupported'])} FAPs unsupported; the median key asked guide forces for "
        f"{float(np.median([k['guide_share'] for k in built])):.0%} of its move (docs/build.md).",
        "",
        "Each row is one key of a low-level FAP: the reference value asked and the one the simulated "
        "target performs, how far its feature point moved against what the reference value says "
        "(ratio) and the angle to the FAP's direction, the share of its move along the direction that "
        "guide forces rather than muscles and the jaw asked for, and the muscles and jaw used.",
        "",
        "![contact sheet](contact-sheet.png)",
        "",
        "| FAP | name | key | asked | reference | ratio | angle | guide | muscles / jaw | seconds |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key in report["keys"]:
        actuators = ", ".join(f"{m} {c:.2f}" for m, c in key["muscles"].items() if c) or "-"
        if key["jaw"]:
            actuators += "; jaw " + ", ".join(f"{k} {v:.3f}" for k, v in key["jaw"].items())
        if key["supported"]:
            lines.append(
                f"| {key['fap']} | {key['name']} | {'+' if key['sign'] > 0 else '-'} | "
                f"{key['requested_reference']:g} | {key['reference']:g} | {key['ratio']:.2f} | "
                f"{key['angle']:.1f} | {key['guide_share']:.2f} | {actuators} | {key['seconds']:.1f} |"
            )
        else:
            lines.append(
                f"| {key['fap']} | {key['name']} | {'+' if key['sign'] > 0 else '-'} | "
                f"{key['requested_reference']:g} | not built | | | | {key['reason']} | {key['seconds']:.1f} |"
            )
    lines += ["", "## Keys and range per FAP", ""]
    lines += [
        "Each FAP is simulated at its reference value, then at doubling values up the range that "
        "real streams drive it to (`afm.builder.mapping.FAP_RANGES`); the climb stops where the "
        "anatomy saturates or a stronger key fails its checks. The player holds the last key's "
        "shape beyond it.",
        "",
        "| FAP | name | range asked | keys built | top of the range reached |",
        "|---|---|---|---|---|",
    ]
    for number in sorted({k["fap"] for k in report["keys"]}):
        keys = [k for k in report["keys"] if k["fap"] == number]
        asked = [k["requested_reference"] for k in keys]
        built = sorted(k["reference"] for k in keys if k["supported"])
        low, high = min(asked + [0]), max(asked + [0])
        reach = f"{min(built + [0]):g} .. {max(built + [0]):g}" if built else "-"
        lines.append(
            f"| {number} | {keys[0]['name']} | {low:g} .. {high:g} | "
            f"{', '.join(f'{b:g}' for b in built) or 'none'} | {reach} |"
        )
    lines += ["", "## Unsupported FAPs", ""]
    lines += [
        f"* {n} {fapstream.FAPS[int(n)].name}: {why}" for n, why in report["unsupported"].items()
    ]
    lines += ["", "## Visemes and expressions", ""]
    lines += [
        f"* {t['kind']} {t['description']}; strength {t.get('strength', 1):g}"
        + ("" if t["converged"] else "; the equilibrium did not converge in the step budget")
        for t in report["high_level"]
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    model_path, report_path, folder = sys.argv[1], sys.argv[2], Path(sys.argv[3])
    model = afm.load(model_path)
    # A 256-colour palette keeps the sheet small in the repository (shading survives it well).
    Image.fromarray(sheet(model)).quantize(256).save(folder / "contact-sheet.png", optimize=True)
    report = json.loads(Path(report_path).read_text())
    (folder / "build-report.md").write_text(report_markdown(report))
    print(f"wrote {folder / 'contact-sheet.png'} and {folder / 'build-report.md'}")


if __name__ == "__main__":
    main()
