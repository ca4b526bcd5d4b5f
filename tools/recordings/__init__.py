"""The Rerun recordings a run leaves: opening them in the viewer or as a screenshot
(``view``) and repairing those of a killed process (``repair``)."""
