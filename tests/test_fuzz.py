"""A short run of the `.sgim` fuzzer (tests/fuzz_sgim.py) in the default suite; `make fuzz` runs it
longer. SKINGIM_FUZZ_SECONDS sets the budget (default 60 s)."""

from __future__ import annotations

import os

from tests import fuzz_sgim


def test_fuzz_reader_and_decoder(tmp_path):
    seconds = float(os.environ.get("SKINGIM_FUZZ_SECONDS", 60))
    counts = fuzz_sgim.run(seconds, corpus_dir=tmp_path)
    assert counts["seeds"] >= 5  # every codec of this build has a seed
    assert counts["bytes"] >= 10 and counts["hostile"] >= 10
    # the byte mutations are nearly all refused; some hostile files decode (edits the decoder may
    # accept, e.g. a changed fps), most are refused with one line
    assert counts.get("bytes_exit_2", 0) > 0.9 * counts["bytes"]
    assert counts.get("hostile_exit_2", 0) > 0 and counts.get("hostile_exit_0", 0) > 0
