"""`save` and `load` for .afm files: the format version decides which module reads the archive."""

from __future__ import annotations

import contextlib
import io
import json
import os
import zipfile
from typing import IO

from afm import _afm_zip
from afm.errors import AFMFormatError
from afm.model import AnimatableFaceModel
from fapstream.atomic import atomic_output

#: Largest total size of the arrays that `load` unpacks, unless told otherwise (2 GiB).
DEFAULT_MAX_BYTES = 2 * 1024**3
#: The sample's manifest is 50 KB; parsed JSON can take 25 times its text (empty objects), so the
#: cap bounds what a hostile manifest costs beyond the arrays' limit.
_MANIFEST_LIMIT = 4 * 1024**2
_READERS = {version: _afm_zip.read for version in _afm_zip.VERSIONS}
_LATEST = max(_READERS)


def save(model: AnimatableFaceModel, target: str | os.PathLike | IO[bytes]) -> None:
    """Write ``model`` as an .afm file (the newest format version), atomically for a path."""
    if hasattr(target, "write"):
        _write(model, target)
        return
    with atomic_output(target, binary=True) as handle:
        _write(model, handle)


def _write(model: AnimatableFaceModel, handle: IO[bytes]) -> None:
    with zipfile.ZipFile(handle, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=6) as archive:
        _afm_zip.write(model, archive)


def load(
    source: str | os.PathLike | IO[bytes], *, max_bytes: int = DEFAULT_MAX_BYTES
) -> AnimatableFaceModel:
    """Read an .afm file into memory (nothing is extracted to disk, nothing is unpickled).

    Every member's shape, dtype and indices are checked, and the manifest and arrays may unpack
    to at most ``max_bytes`` in all; members are read in chunks into arrays allocated once, after
    their headers are checked, so that memory stays within that limit (plus about a megabyte,
    and what the manifest of at most 4 MiB takes parsed). Raises `AFMFormatError` for anything
    wrong: not a zip, truncated, a missing or corrupt member, a wrong shape or dtype, an index
    out of bounds, an object array, an oversized member, a number that is NaN, infinite or
    beyond 1e30 (a key reference beyond 2**31, a ``per_unit`` beyond 1e20), a model without
    parts or without a skin, a format version newer than this afmplay reads.
    """
    filename = str(
        os.fspath(source)
        if isinstance(source, (str, os.PathLike))
        else getattr(source, "name", "<afm>")
    )
    with contextlib.ExitStack() as stack:
        try:
            if isinstance(source, (str, os.PathLike)):
                handle = stack.enter_context(open(source, "rb"))  # noqa: SIM115 (closed by the stack)
            elif _seekable(source):
                handle = source
            else:  # zipfile needs to seek: a pipe is read whole (its size is the caller's)
                handle = io.BytesIO(source.read())
        except OSError as error:
            raise AFMFormatError(f"cannot read: {error.strerror}", filename) from None
        try:
            archive = stack.enter_context(zipfile.ZipFile(handle))
        except _afm_zip.ARCHIVE_ERRORS as error:  # a damaged central directory raises any of these
            raise AFMFormatError(
                f"not an .afm file (not a readable zip archive: {error})", filename
            ) from None
        manifest, size = _manifest(archive, filename)
        version = manifest.get("version")
        if manifest.get("format") != _afm_zip.FORMAT:
            raise AFMFormatError(f"not an .afm file (format {manifest.get('format')!r})", filename)
        if not isinstance(version, int) or isinstance(version, bool) or version < 1:
            raise AFMFormatError(f"manifest: bad format version {version!r}", filename)
        if version > _LATEST:
            raise AFMFormatError(
                f"written in .afm format version {version}; this afmplay reads up to version "
                f"{_LATEST}: upgrade afmplay to load it",
                filename,
            )
        return _READERS[version](archive, manifest, filename, max_bytes - size)


def _seekable(source: IO[bytes]) -> bool:
    try:
        return bool(source.seekable())
    except (AttributeError, OSError, ValueError):
        return False


def _manifest(archive: zipfile.ZipFile, filename: str) -> tuple[dict, int]:
    """The manifest, and the bytes its text took (they count against the size limit)."""
    try:
        info = archive.getinfo("manifest.json")
    except KeyError:
        raise AFMFormatError(
            "not an .afm file (no manifest.json in the archive)", filename
        ) from None
    too_large = AFMFormatError(
        f"manifest.json is implausibly large (over {_MANIFEST_LIMIT} bytes)", filename
    )
    if info.file_size > _MANIFEST_LIMIT:
        raise too_large
    try:
        with archive.open(info) as handle:
            text = handle.read(_MANIFEST_LIMIT + 1)
        if len(text) > _MANIFEST_LIMIT:  # the zip header understated it
            raise too_large
        manifest = json.loads(text)
    except AFMFormatError:
        raise
    except _afm_zip.ARCHIVE_ERRORS as error:
        raise AFMFormatError(f"manifest.json cannot be read: {error}", filename) from None
    if not isinstance(manifest, dict):
        raise AFMFormatError("manifest.json must hold an object", filename)
    return manifest, len(text)
