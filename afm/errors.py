"""The errors of the afm package: one base class, one subclass per kind of input."""

from __future__ import annotations


class AFMError(ValueError):
    """Base of every error about a face model or its inputs (a mesh, FDPs, FAPU, an .afm file)."""

    def __init__(self, message: str, filename: str | None = None, line: int | None = None) -> None:
        self.message = message
        self.filename = filename
        self.line = line
        where = ""
        if filename:
            where = f"{filename}:{line}: " if line is not None else f"{filename}: "
        super().__init__(where + message)


class MeshError(AFMError):
    """A mesh file that cannot be read or holds no usable geometry."""


class FDPError(AFMError):
    """A feature-point file or map that is wrong: unknown point, duplicate, index out of range..."""


class FapuError(AFMError):
    """FAPU that cannot be measured from the feature points, or that make no sense."""


class AFMFormatError(AFMError):
    """An .afm file that is truncated, corrupt, inconsistent or from a newer format version."""
