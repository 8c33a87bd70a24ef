"""The paper's world does not move: scenario drives reproduce those of the code before
issue 16 (03014d2), whose committed results depend on them.

The record (``tests/data/reproducibility.json``, ``python tests/reproducibility.py
--record``) holds each drive's SHA-256 over its arrays and a 64-sample summary. The code of
03014d2 gives the same digests as the current code in the recorded environment
(``git archive 03014d2 | tar -x -C /tmp/base``; ``PYTHONPATH=/tmp/base python -c ...`` with
:func:`tests.reproducibility.drive_arrays`): the drives have not changed since. Bits hold
in the recorded environment only (tests/reproducibility.py); elsewhere the drives must
agree to 1e-8 relative.
"""

from __future__ import annotations

import pytest
import reproducibility as rep


@pytest.mark.parametrize("scenario_id", rep.DRIVES)
def test_scenario_drive_is_bit_identical_to_the_record(scenario_id):
    rec = rep.record()
    same, why = rep.bit_for_bit(rec["environment"])
    if not same:
        pytest.skip(f"bit-for-bit holds in the recorded environment only ({why}); "
                    "the agreement test below still runs")
    assert rep.digest(rep.drive_arrays(scenario_id)) == rec["drives"][scenario_id]["digest"]


@pytest.mark.parametrize("scenario_id", rep.DRIVES)
def test_scenario_drive_agrees_with_the_record(scenario_id):
    rep.assert_agrees(rep.drive_arrays(scenario_id),
                      rep.record()["drives"][scenario_id]["summary"])
