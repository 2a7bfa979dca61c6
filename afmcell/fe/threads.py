"""How many threads one FE run uses: the element loop and PARDISO's factorisation.

One setting for both (they run one after the other, never at once). Default: the
``AFMCELL_THREADS`` environment variable if set, else 2 where the process may use two or more
cores (the element loop is split in two, fe/assembly.py; PARDISO may use more if told).
Worker processes of a pool (batch, surrogate builds, FE curve generation) run
:func:`single_threaded` first: a pool already fills the cores, and two threads per process
on a busy machine were measured 10-15 % slower than one (docs/fe_bench.md, session 5).
``MKL_NUM_THREADS`` / ``MKL_DOMAIN_NUM_THREADS``, where set, still decide PARDISO's count.
"""

from __future__ import annotations

import os

_N: int | None = None


def available_cores() -> int:
    """CPUs this process may run on (its affinity mask where the platform has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:                       # pragma: no cover (macOS, Windows)
        return max(1, os.cpu_count() or 1)


def fe_threads(n: int | None = None) -> int:
    """Set (``n`` >= 1) and return the number of threads of an FE run."""
    global _N
    if n is not None:
        if isinstance(n, bool) or int(n) != n or int(n) < 1:
            raise ValueError(f"threads must be a whole number >= 1, got {n!r}")
        _N = int(n)
    if _N is None:
        env = os.environ.get("AFMCELL_THREADS", "").strip()
        _N = max(1, int(env)) if env.isdigit() else min(2, available_cores())
    return _N


def single_threaded() -> None:
    """Initializer of pool workers: one thread per process."""
    fe_threads(1)
