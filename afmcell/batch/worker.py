"""A work unit and the function that runs it, in a local process or on a Dask worker.

A unit is a file and a range of curve indices ``[start, stop)`` (``stop`` None: to the end).
The worker opens the file itself and iterates its curves with the streaming reader, so a
16 384-curve map is never in memory at once: one curve and its result at a time, and the
unit's results (JSON text) until the unit is handed back. Every failure -- unreadable file,
missing metadata, no contact, no convergence, or a bug -- becomes a failure record with its
reason; nothing propagates out of :func:`iter_unit` / :func:`run_unit`.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field

from ..errors import AfmcellError
from ..io.readers import iter_curves
from .settings import Backend, make_settings, resolve
from .tables import data_curve


@dataclass(frozen=True)
class WorkUnit:
    path: str                      # absolute path of the file
    rel: str                       # path relative to the batch folder (the record's "file")
    condition: str
    sha256: str | None
    settings: dict                 # effective settings (a plain dict)
    settings_hash: str
    reader_overrides: dict = field(default_factory=dict)
    start: int = 0
    stop: int | None = None
    skip: frozenset = frozenset()  # indices already done


@dataclass
class UnitOutcome:
    lines: list                    # [(ok: bool, json text without seq)]
    n_curves: int | None           # the file's curve count, if the unit read it to its end
    unit: WorkUnit | None = None
    fit_seconds: float = 0.0
    read_seconds: float = 0.0


_CACHE: dict = {}


def _backend_parts(backend: Backend, settings: dict, shash: str):
    key = (backend, shash)
    if key not in _CACHE:
        if len(_CACHE) > 64:
            _CACHE.clear()
        _CACHE[key] = (resolve(backend.reader), resolve(backend.fit),
                       make_settings(backend, settings))
    return _CACHE[key]


# settings fields that the readers also take (a settings file may give the spring constant)
READER_FIELDS = ("spring_constant", "sensitivity", "tip_radius", "half_angle")


def _reader_kwargs(settings_obj, overrides: dict) -> dict:
    """Reader options: the settings' own calibration values, explicit overrides winning."""
    get = settings_obj.get if isinstance(settings_obj, dict) else \
        (lambda k: getattr(settings_obj, k, None))
    out = {k: v for k in READER_FIELDS if (v := get(k)) is not None}
    out.update({k: v for k, v in overrides.items() if v is not None})
    return out


def _reason(err: BaseException) -> tuple[str, str]:
    if isinstance(err, AfmcellError):
        return type(err).__name__, str(err)
    text = " ".join(str(err).split()) or "no message"
    return type(err).__name__, f"unexpected {type(err).__name__}: {text}"


def _head(unit: WorkUnit, index) -> dict:
    return {"file": unit.rel, "index": index, "condition": unit.condition,
            "sha256": unit.sha256, "settings_hash": unit.settings_hash}


def _failure(unit: WorkUnit, index, err: BaseException) -> tuple[bool, str]:
    etype, reason = _reason(err)
    rec = {"record": "afmcell.batch.failure", **_head(unit, index), "error": etype,
           "reason": reason}
    return False, json.dumps(rec, allow_nan=False)


def iter_unit(unit: WorkUnit, backend: Backend = Backend()):
    """Fit the curves of one unit, yielding ``(ok, json_text, fit_seconds, read_seconds)`` per
    curve as it is done, then a final ``UnitOutcome([], n_curves, unit)`` (never raises).

    ``fit_seconds`` is the fit call alone, ``read_seconds`` the reader's time to produce the
    curve: the rest of a batch's wall time is the batch machinery (benchmark)."""
    try:
        reader, fit, settings_obj = _backend_parts(backend, unit.settings, unit.settings_hash)
    except Exception as err:  # bad settings or backend: the unit fails as a whole
        yield (*_failure(unit, unit.start if unit.stop == unit.start + 1 else None, err), 0.0,
               0.0)
        yield UnitOutcome([], None, unit)
        return
    index = unit.start
    exhausted = False
    seek = unit.start if reader is iter_curves else 0   # the readers skip without converting
    i = seek - 1
    try:
        t_read = time.perf_counter()
        kw = _reader_kwargs(settings_obj, unit.reader_overrides)
        it = iter(reader(unit.path, start=seek, **kw) if seek else reader(unit.path, **kw))
        for i, curve in enumerate(it, start=seek):
            read_dt = time.perf_counter() - t_read
            index = i + 1
            if i < unit.start or i in unit.skip:
                continue
            if unit.stop is not None and i >= unit.stop:
                break
            t0 = time.perf_counter()
            try:
                res = fit(curve, settings_obj)
                dt = time.perf_counter() - t0
                d = res.to_dict() if hasattr(res, "to_dict") else dict(res)
                xy = data_curve(d)
                rec = {"record": "afmcell.batch.result", **_head(unit, i),
                       "elapsed_s": round(dt, 6),
                       "x_range": None if xy is None else [float(xy[0][0]), float(xy[0][-1])],
                       "result": d}
                out = (True, json.dumps(rec, allow_nan=False), dt, read_dt)
            except BaseException as err:  # noqa: B902 - some readers raise BaseException
                if isinstance(err, _PASS):
                    raise
                out = (*_failure(unit, i, err), time.perf_counter() - t0, read_dt)
            yield out
            t_read = time.perf_counter()
        else:
            exhausted = True
            if i < 0:
                raise _Empty(f"{unit.rel}: the file holds no curves")
    except BaseException as err:  # noqa: B902
        if isinstance(err, _PASS):
            raise
        # reading failed at curve `index`: a file that yields nothing fails as a whole
        yield (*_failure(unit, index if index > 0 or unit.start > 0 else None, err), 0.0, 0.0)
        yield UnitOutcome([], None, unit)
        return
    yield UnitOutcome([], (i + 1) if exhausted and i >= seek else None, unit)


def run_unit(unit: WorkUnit, backend: Backend = Backend()) -> UnitOutcome:
    """The whole unit at once (for Dask): its records as JSON text."""
    lines, fit_total, read_total, last = [], 0.0, 0.0, None
    for item in iter_unit(unit, backend):
        if isinstance(item, UnitOutcome):
            last = item
        else:
            lines.append(item[:2])
            fit_total += item[2]
            read_total += item[3]
    last.lines, last.fit_seconds, last.read_seconds = lines, fit_total, read_total
    return last


def worker_loop(tasks, results, backend: Backend) -> None:
    """A local pool process: take units from ``tasks`` until ``None``; stream each record to
    ``results`` as ``("line", ok, text, seconds)``, then ``("unit", outcome)``."""
    from ..fe.threads import single_threaded
    single_threaded()                    # the pool fills the cores (--refine fe runs FE here)
    try:
        while True:
            unit = tasks.get()
            if unit is None:
                break
            for item in iter_unit(unit, backend):
                if isinstance(item, UnitOutcome):
                    results.put(("unit", item.n_curves, item.unit))
                else:
                    results.put(("line", *item))
    finally:
        results.put(("exit",))


class _Empty(AfmcellError):
    """A file with no curves at all."""


_PASS = (KeyboardInterrupt, SystemExit, GeneratorExit)
