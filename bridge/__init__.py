"""What the emulator and the controller share: wire contract, sessions, clocks, telemetry."""
