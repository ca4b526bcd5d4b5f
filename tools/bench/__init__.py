"""Benchmarks (``suite``, JSON out) and the child programs they start with ``python -m``
(``jit_probe``, ``floor``, ``busy``)."""
