"""matplotlib set-up shared by every tool that draws: studies and reports run headless."""


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display on a bench machine or in CI)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
