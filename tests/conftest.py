"""Shared fixtures: paths to the shared corpus (tests that use it skip when it is absent)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
CORPUS = SHARED / "corpus"


def corpus_path(*parts: str) -> Path:
    """A path under ../shared/corpus, skipping the calling test when it is not there."""
    path = CORPUS.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"shared corpus not present: {path}")
    return path


def corpus_files(folder: str, pattern: str) -> list[Path]:
    base = CORPUS / folder
    return sorted(base.glob(pattern)) if base.exists() else []


# Property tests: a quick profile for every run, a long one for a deeper search
# (HYPOTHESIS_PROFILE=long python -m pytest tests/test_fap_properties.py).
settings.register_profile(
    "default", max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile(
    "long", max_examples=3000, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))
