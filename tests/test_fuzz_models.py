"""A short seeded run of the face-model fuzz targets (bench/fuzz_models.py): every mutated case
is read without error or raises the reader's own error class.

The long runs go through bench/fuzz.py, each case in a bounded process; this one runs in the
test process, so a crash or a memory blow-up would take the test run with it.
"""

import random
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
from fuzz_models import TARGETS  # noqa: E402

CASES = {"afm": 60, "fdp": 150, "mesh": 100}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(TARGETS))
def test_mutated_inputs_raise_only_the_readers_own_errors(name, tmp_path):
    target = TARGETS[name]
    seeds = [(path, path.read_bytes()) for path in target.seeds()]
    assert seeds, "no seed files"
    outcomes = {"read": 0, "refused": 0}
    for number in range(CASES[name]):
        rng = random.Random(f"{name}-{number}")
        seed, data = rng.choice(seeds)
        case = tmp_path / f"case{number}{target.suffix}"
        case.write_bytes(target.mutate(data, rng))
        try:
            target.run(case)
            outcomes["read"] += 1
        except target.allowed:
            outcomes["refused"] += 1
        except Exception as error:
            raise AssertionError(f"case {number} (from {seed.name}): {error!r}") from error
        case.unlink()
    # the mutations neither always break the file nor never do
    assert outcomes["read"] and outcomes["refused"], outcomes


def test_each_target_names_its_public_reader_and_errors():
    import afm

    assert TARGETS["afm"].allowed == (afm.AFMFormatError,)
    assert TARGETS["fdp"].allowed == (afm.FDPError,)
    assert TARGETS["mesh"].allowed == (afm.MeshError,)
    assert {t.suffix for t in TARGETS.values()} == {".afm", ".fdp", ".obj"}
