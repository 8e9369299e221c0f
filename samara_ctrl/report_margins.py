"""The report's view of a controller's loop margins.

The margins themselves are computed in :mod:`samara_ctrl.controllers.margins`
(python-control's crossings with the sampled-loop corrections and ∞ where no
crossing exists); :func:`samara_ctrl.controllers.loop_margins` uses them, so
the report, ``LQRController.margins()`` and ``summary()`` agree.
"""

from __future__ import annotations

from samara_ctrl.controllers.margins import INF_NOTES, channel_loop, classical_margins

__all__ = ["classical_margins", "lqr_channel_loop", "controller_margins", "INF_NOTES"]

#: The loop of one LQR input channel (:func:`samara_ctrl.controllers.margins.channel_loop`).
lqr_channel_loop = channel_loop


def controller_margins(ctrl) -> dict:
    """An LQR design's summary, with each channel's classical and disk margins.

    Parameters
    ----------
    ctrl : LQRController
        The design.

    Returns
    -------
    dict
        ``ctrl.summary()`` (its ``margins`` come from
        :func:`samara_ctrl.controllers.loop_margins`).
    """
    return ctrl.summary()
