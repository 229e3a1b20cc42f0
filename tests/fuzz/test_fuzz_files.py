"""Bounded seeded fuzzing of each file MG-Nav reads (a few seconds in CI); any crash, hang, lost record or
silently wrong value fails the test, and crashing inputs are kept under corpus/ (replayed below).
Longer: MGNAV_FUZZ_ITERATIONS=20000 python -m pytest tests/fuzz"""

import pytest
from fuzz_kit import CORPUS, all_targets, classify, fuzz, iterations

TARGETS = ["graph", "graph header (1-bit flips)", "keyframes.npz", "episodes.json", "episodes.json.gz", "TUM poses",
           "COLMAP images.txt", "COLMAP images.bin", "results episodes.jsonl"]


@pytest.fixture(scope="module")
def targets(tmp_path_factory):
    return {t.name: t for t in all_targets(tmp_path_factory.mktemp("fuzz-seeds"))}


@pytest.mark.parametrize("name", TARGETS)
def test_mutations_fail_cleanly(targets, name, tmp_path):
    target = targets[name]
    counts, findings = fuzz(target, iterations(), seed=17, work=tmp_path)
    assert sum(counts.values()) == iterations()
    assert not findings, f"{name}: {dict(counts)}; first findings: {findings[:3]}"


@pytest.mark.parametrize("name", TARGETS)
def test_the_seed_file_loads(targets, name, tmp_path):
    assert classify(targets[name], targets[name].seed, tmp_path / "case") == ("accepted", "")


@pytest.mark.parametrize("case", sorted(p for p in CORPUS.rglob("*.bin")) or [None],
                         ids=lambda p: "none" if p is None else f"{p.parent.name}/{p.name}")
def test_kept_cases_stay_clean(targets, case, tmp_path):
    if case is None:
        pytest.skip("no kept case")
    outcome, detail = classify(targets[case.parent.name], case.read_bytes(), tmp_path / "case")
    assert outcome in ("accepted", "clean error"), detail
