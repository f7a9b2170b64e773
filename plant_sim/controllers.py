"""The controller factory that the bench, the CLI, campaigns and the study
share: the shipped daemon's control step without a bus, for ``simulate``.

It lives beside the batch simulator (``plant_sim.sim``), not in the study, so
the bench and campaigns do not import the study to get a controller.
"""

from __future__ import annotations


def make_controller(mode, config=None, gains=None):
    """The shipped daemon's control step in ``mode`` (None: passive) without a
    bus. ``config``, a ``palsctl.config.Config``, gives the limits, gains,
    acceleration source, calibration and period the daemon would run with
    (campaigns); None: the shipped defaults (systemd/palsctl.toml). ``gains``, a
    gain set, replaces the configuration's."""
    if mode is None:
        return None
    from palsctl.runtime.batch import BatchController
    return BatchController(config, mode=mode, gains=gains)
