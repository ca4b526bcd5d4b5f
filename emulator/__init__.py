"""The plants: the paper's discrete SISO test plant and Kundur's two-area system with the UPFC
(``emulator.two_area``), its ambient excitation, scenarios and modal analysis."""

from emulator.arma_plant import ArmaPlant

__all__ = ["ArmaPlant"]
