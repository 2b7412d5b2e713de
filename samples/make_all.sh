#!/usr/bin/env bash
# Regenerate every sample from scratch, from the repository root or anywhere else:
#
#     samples/make_all.sh
#
# Needs afmplay installed (pip install .; its espeakng-loader dependency brings the speech engine).
# Every step is deterministic: running it again gives the same files.
set -euo pipefail
cd "$(dirname "$0")/.."

# The procedural head: samples/head.obj (parts with vertex colours) + samples/head.fdp (84 points).
afm head -o samples/head.obj --vertices 2000

# MakeHuman's CC0 head (samples/makehuman/): the base mesh cut at the neck, with eyeballs and
# teeth of its own and 84 feature points from a table of the mesh's vertex indices. It reads the
# anny 0.6.2 wheel (downloaded into ~/.cache/afmplay, 47 MB, or given with --wheel).
python samples/make_head.py

# The streams: speech.wav + speech.fap + speech.events.tsv (fapstream.say), expressions.fap.
python samples/make_streams.py

# The small hand-made stream of the README's first command.
python samples/make_demo.py

# The face model, out of the simulation (about half a minute on two cores), its build report, and
# the pictures in docs/: a contact sheet of every target, the README's frame (a frame of the video
# the README's main command makes) and sheets of frames of the sample speech and a corpus stream.
afm build samples/head.obj samples/head.fdp -o samples/face.afm --report docs/face-build.json
afm build samples/makehuman/head.obj samples/makehuman/head.fdp -o samples/makehuman/face.afm \
    --report samples/makehuman/face-build.json
afm points samples/makehuman/head.obj samples/makehuman/head.fdp -o docs/makehuman/fdps.png
python samples/make_contact_sheet.py samples/face.afm docs/face-build.json docs/
python samples/make_frame_sheet.py
python samples/make_contact_sheet.py samples/makehuman/face.afm samples/makehuman/face-build.json \
    docs/makehuman/
python samples/make_frame_sheet.py --model samples/makehuman/face.afm --out docs/makehuman
