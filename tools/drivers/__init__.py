"""The drivers that compose plant and controller outside the paced processes: the batch
run (``batch``: both in one process, no wire) and the supervisor of the emulator-controller
process pair (``pair``)."""
