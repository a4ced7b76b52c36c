"""Fuzzing: seeded corrupted logs through every command that reads logs.

A sample of the seeds ``tortoise bench fuzz`` runs (docs/log-format.md gives the long run's
counts): no traceback, no silent acceptance of what the format forbids, nothing printed but the
one ``tortoise: error:`` line, no refusal of a legal variant.
"""

import filecmp
import shutil
from collections import Counter

import pytest

from replay.benchmarks.fuzz import COMMANDS, OUTCOMES, classify, fuzz
from replay.log.corrupt import FILE_KINDS, MANIFEST_RULES, Corruption, corrupt, write_base_log


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    return write_base_log(tmp_path_factory.mktemp("fuzz") / "base")


def test_a_seeded_sample_gives_only_right_answers(tmp_path):
    result = fuzz(16, seed=2026, workdir=tmp_path)
    bad = {k: result[k] for k in ("traceback", "silent", "noise", "hang", "false_refusal")}
    assert bad == dict.fromkeys(bad, 0), "\n".join(sum(result["examples"].values(), []))
    assert result["runs"] == 16 * len(COMMANDS) - 4  # every fourth variant a stereo log, without visual evaluate
    assert result["refused"] > 0 and result["accepted"] > 0  # the sample holds both kinds


def test_corruptions_are_reproducible_and_reach_every_file_kind_and_field(base, tmp_path):
    kinds, fields = Counter(), set()
    for seed in range(120):
        log = tmp_path / f"v{seed}"
        shutil.copytree(base, log, symlinks=True)
        c = corrupt(log, seed)
        kinds[c.kind] += 1
        if c.kind == "manifest":
            fields.update(f for f in MANIFEST_RULES if c.description.startswith(f + " ") or c.description == f)
        shutil.rmtree(log)
        for stray in tmp_path.glob(f"v{seed}.*"):
            stray.unlink()
    assert set(kinds) == set(FILE_KINDS)
    assert len(fields) >= 6  # fields are drawn uniformly (1 in 11 seeds is a manifest one); the long run reaches all

    a, b = tmp_path / "a", tmp_path / "b"
    shutil.copytree(base, a)
    shutil.copytree(base, b)
    assert str(corrupt(a, 12345)) == str(corrupt(b, 12345))
    cmp = filecmp.dircmp(a, b)
    assert not cmp.diff_files and not cmp.left_only and not cmp.right_only


def test_outcomes_are_classified_by_what_a_command_reads():
    forbidden_image = Corruption("colour", "colour", "truncated", True)
    ok = {"rc": 0, "exception": None, "stdout": "", "stderr": "", "warnings": []}
    assert classify(forbidden_image, COMMANDS["log check"][1], ok) == "silent"
    assert classify(forbidden_image, COMMANDS["log info"][1], ok) == "accepted"  # info reads no images
    refused = dict(ok, rc=1, stderr="tortoise: error: LOG/frames/x.png: not a readable PNG\n")
    assert classify(forbidden_image, COMMANDS["log check"][1], refused) == "refused"
    noisy = dict(refused, stderr="libpng error: IDAT: CRC error\n" + refused["stderr"])
    assert classify(forbidden_image, COMMANDS["log check"][1], noisy) == "noise"
    legal = Corruption("telemetry", "structure", "CRLF line endings", False)
    assert classify(legal, COMMANDS["log info"][1], refused) == "false_refusal"
    crashed = dict(ok, rc=None, exception="IndexError: index 0 is out of bounds")
    assert classify(legal, COMMANDS["log info"][1], crashed) == "traceback"
    assert set(OUTCOMES) >= {"traceback", "silent", "noise", "hang"}
