"""Everything around the two processes: the command line (``cli``), the batch driver and the
process-pair supervisor (``drivers``), the studies (``studies``), ringdown analysis and
reports (``analysis``), recordings (``recordings``), benchmarks (``bench``) and the test
harnesses (``harness``). Tools import the emulator, the controller and the bridge; nothing
imports tools."""
