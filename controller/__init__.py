"""The add-on self-tuning controller (CRLS identifier + pole-shift law) and its process."""

from controller.self_tuning import SelfTuningController, STConfig

__all__ = ["STConfig", "SelfTuningController"]
