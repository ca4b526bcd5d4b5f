"""The controllers (numba kernels and the objects that own their arrays) and their process:
the paper's CRLS identifier + pole-shift law (``SelfTuningController``) and the two-area
plant's self-tuning add-on built on it (``SelfTuningAddon``)."""

from controller.addon import AddonConfig, SelfTuningAddon
from controller.self_tuning import SelfTuningController, STConfig

__all__ = ["AddonConfig", "STConfig", "SelfTuningAddon", "SelfTuningController"]
