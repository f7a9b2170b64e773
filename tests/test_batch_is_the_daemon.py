"""The batch controller is the daemon's control step: built from the same
configuration it holds the same rungs (the daemon always loads its calibration,
``load_calibration_for``; a PID batch without one had no virtual anti-roll bar and
no re-allocation, so a lost corner zeroed all four where the daemon re-allocates:
the campaign's PALS-PID with one derated actuator survived 34 % of runs, FAULT
86 % of the time)."""

import pytest

from palsctl.config import Config
from palsctl.runtime.batch import BatchController
from palsctl.runtime.step import ControlStep, load_calibration_for


@pytest.mark.parametrize("mode", ["PID", "FF_PID", "OFF"])
def test_the_batch_holds_the_daemons_rungs(mode):
    cfg = Config()
    daemon = ControlStep(cfg, load_calibration_for(cfg), None)
    batch = BatchController(cfg, mode=mode).step
    assert sorted(batch.laws) == sorted(daemon.laws)
    assert batch.laws.get("VIRTUAL_ARB") is not None
    assert batch.estimator is not None
