import functools
import os
import pathlib
import tempfile

import pytest

# numba: cache into a temporary folder so tests never depend on a stale cache in the tree
os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(tempfile.gettempdir(), "afmcell-numba-cache"))

ROOT = pathlib.Path(__file__).resolve().parents[1]
SAMPLE_CURVES = ROOT / "sample_curves"


@functools.lru_cache(maxsize=1)
def analytic_curves() -> pathlib.Path:
    """The analytic stand-in's 40 curves (``afmcell generate -n 20 --seed 0``, the bundled set
    before the FE-made one; 5 s), in a temporary folder, once per session: the tests of the
    curve pipeline (issue 2) that were written against it run on it."""
    from afmcell.fitting.synth import generate
    out = pathlib.Path(tempfile.mkdtemp(prefix="afmcell-analytic-"))
    generate(out, n=20, seed=0)
    return out


def _fit_first(job):
    from afmcell.fitting.pipeline import fit_file
    path, settings = job
    return next(fit_file(path, settings))


def fit_first_curves(jobs):
    """``[next(fit_file(path, settings)) for path, settings in jobs]``, on up to two forked
    worker processes (CI has two cores; the batch runner forks the same way): the module
    fixtures that fit every sample curve take half the wall time. The results are the
    FitResult objects the workers made (pickled back), in the order of ``jobs``.
    ``AFMCELL_TEST_JOBS=1`` fits in this process, as does a pytest-xdist worker (the suite's
    two workers already hold the two cores)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    jobs = list(jobs)
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    n = int(os.environ.get("AFMCELL_TEST_JOBS", "0")) or min(2, cpus or 1)
    if os.environ.get("PYTEST_XDIST_WORKER") and "AFMCELL_TEST_JOBS" not in os.environ:
        n = 1
    n = min(n, len(jobs))
    if n <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        return [_fit_first(j) for j in jobs]
    # cacl2 curves cost about 3x a Milli-Q curve: hand them out one at a time
    with ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("fork")) as pool:
        return list(pool.map(_fit_first, jobs, chunksize=1))


def _real_curves_dir():
    env = os.environ.get("AFMCELL_REAL_CURVES")
    cands = [pathlib.Path(env)] if env else []
    cands += [ROOT.parent / "shared" / "real_curves", ROOT.parent.parent / "shared" / "real_curves"]
    for c in cands:
        if c.is_dir():
            return c
    return None


REAL_CURVES = _real_curves_dir()


@pytest.fixture
def real_curves():
    """Folder of real measured curves (../shared/real_curves); the test skips without it."""
    if REAL_CURVES is None:
        pytest.skip("../shared/real_curves/ is not present")
    return REAL_CURVES


@functools.lru_cache(maxsize=None)
def _fit_real_file(path: pathlib.Path):
    from afmcell.errors import AfmcellError
    from afmcell.fitting.pipeline import fit_file
    results = []
    try:
        for r in fit_file(path):
            results.append(r)
    except AfmcellError as err:
        return tuple(results), err
    return tuple(results), None


@pytest.fixture
def real_fits(real_curves):
    """``real_fits(name) -> (results, error)``: ``fit_file(real_curves / name)`` with the
    default settings, run once per session (the tests that fit every real file share it):
    the FitResults it yielded, and the afmcell error that ended it (or None)."""
    return lambda name: _fit_real_file(real_curves / name)


@pytest.fixture
def fake_fe_scenes(monkeypatch):
    """Install a stand-in ``afmcell.fe.scenes`` for this test: ``fake_fe_scenes(simulate)``
    returns the module, with a ``SceneSpec`` holding the scene API's fields and Table 1
    defaults and the given ``simulate(spec, *, progress=None, keep_u=True)``."""
    import math
    import sys
    import types
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class SceneSpec:
        geometry: str = "sphere"
        t_c: float = 320e-9
        t_e: float = 26e-9
        R: float = 350e-9
        E_e: float = 115e6
        nu: float = 0.3
        p: float = 80e3
        N: float = 2.6e23
        chi: float = 0.2
        z0: float = -4.0
        C0: float = 3.3e25
        c0: float = 1e-6 / 3e-29
        R_t: float = 20e-9
        half_angle: float = math.radians(15)
        depth: float = 400e-9
        steps: int = 40
        mesh: object = "default"
        solver: str = "auto"
        wall_limit: float = 600.0

    def install(simulate):
        mod = types.ModuleType("afmcell.fe.scenes")
        mod.SceneSpec, mod.simulate = SceneSpec, simulate
        monkeypatch.setitem(sys.modules, "afmcell.fe.scenes", mod)
        return mod
    return install
