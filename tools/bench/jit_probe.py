"""Child program of the JIT benchmark: import and run I-A with pi+st for 1.5 s, print the
seconds it took (a fresh process, so the numba cache is what is measured)."""

import time

_started = time.perf_counter()

from emulator.scenarios import builtin  # noqa: E402 (the import is what is timed)
from tools.drivers.batch import simulate  # noqa: E402


def main() -> None:
    simulate(builtin("I-A"), "pi+st", duration=1.5)
    print(time.perf_counter() - _started)


if __name__ == "__main__":
    main()
