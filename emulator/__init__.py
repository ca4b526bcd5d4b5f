"""The plants: the paper's discrete SISO test plant (and, later, the two-area UPFC system)."""

from emulator.arma_plant import ArmaPlant

__all__ = ["ArmaPlant"]
