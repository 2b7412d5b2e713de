"""Shared fixtures: paths to the shared corpus (tests that use it skip when it is absent), and the
slow tests of test_batch.py."""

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


# The slow tests of test_batch.py (whole batches of clips or builds, worker pools, Dask clusters),
# marked here while that module is being reworked elsewhere; they belong there as
# @pytest.mark.slow. A test renamed there simply runs in the quick run too.
SLOW_BATCH_TESTS = frozenset(
    {
        "test_a_batch_gives_the_frames_of_separate_afmplay_runs",
        "test_the_dask_path_gives_the_same_frames",
        "test_build_batch_builds_each_head_and_fails_a_bad_one_alone",
        "test_a_bad_job_fails_alone_and_is_reported",
        "test_text_jobs_speak",
        "test_complete_outputs_are_told_from_cut_ones",
        "test_ctrl_c_on_the_dask_path_stops_running_jobs_cleanly",
        "test_ctrl_c_stops_the_workers_and_leaves_no_partial_file",
        "test_resume_runs_only_what_is_missing_or_cut",
        "test_a_failed_job_and_a_dead_worker_fail_alone",
        "test_a_worker_keeps_to_the_models_it_has",
    }
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if item.path.name == "test_batch.py" and item.originalname in SLOW_BATCH_TESTS:
            item.add_marker(pytest.mark.slow)
