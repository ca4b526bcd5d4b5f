"""The controller's parameters per plant, keyed by the measurement layout on the wire.

One table serves the batch studies and the controller process, so that a lockstep run over
Zenoh and a batch run of the same scenario configure the same controller.
"""

from bridge.wire import LAYOUT_SISO, LAYOUT_TWO_AREA

PROFILES = {
    # the paper's SISO test: limits +-1 and the full alpha interval (SPEC-ST 6, 7.4a)
    LAYOUT_SISO: {"u_min": -1.0, "u_max": 1.0, "alpha_min": -1.0},
    # the UPFC add-on: delta m_se within +-0.55 (the paper's), alpha_min 0.5 (SPEC-ST 7.4a)
    LAYOUT_TWO_AREA: {"u_min": -0.55, "u_max": 0.55, "alpha_min": 0.5},
}


def addon_profile(layout: int) -> dict:
    """SelfTuningController keyword arguments for a plant's measurement layout."""
    try:
        return dict(PROFILES[layout])
    except KeyError:
        raise ValueError(f"no controller profile for measurement layout {layout}") from None
