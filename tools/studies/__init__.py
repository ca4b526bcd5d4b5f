"""The studies over batch runs, one module each: Table II (``table2``), PI tuning
(``tune_pi``), the delay margin (``delay``), commissioning (``commission``), the adaptive
study (``adaptive``) and the paper's SISO test (``siso``); ``runs`` holds what they share
(a run description, its inter-area row, the process pool)."""
