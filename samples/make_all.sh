#!/usr/bin/env bash
# Regenerate every sample from scratch, from the repository root or anywhere else:
#
#     samples/make_all.sh
#
# Needs afmplay installed (pip install .) and, for the speech sample only, espeak-ng
# (apt-get install espeak-ng). Every step is deterministic: running it again gives the same files.
set -euo pipefail
cd "$(dirname "$0")/.."

# The procedural head: samples/head.obj (parts with vertex colours) + samples/head.fdp (84 points).
afm head -o samples/head.obj --vertices 2000

# The streams: speech.wav + speech.fap + speech.events.tsv (espeak-ng), expressions.fap.
python samples/make_streams.py

# The small hand-made stream of the README's first command.
python samples/make_demo.py

# The face model. `afm build` (the physics, afm/builder/) is still being written: this step runs
# only once the command exists, and is skipped with a message until then.
if afm build --help >/dev/null 2>&1; then
    afm build samples/head.obj samples/head.fdp -o samples/face.afm
else
    echo "skipped samples/face.afm: 'afm build' is not available yet"
fi
