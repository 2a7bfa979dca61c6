"""The session-4 speed changes of the FE driver keep the answer (docs/fe_bench.md, Session 4).

- Newton stops at once on an ascent direction (the line search could not succeed there);
- the element assembly of a state is reused for its repeated mode-2 evaluations, bit for bit;
- the scenes' driver settings (exact contact tangent near convergence, one multiplier update
  per increment between output depths, growth after quick increments only) give the same
  curve as the previous settings (within 1e-3, or a few times Newton's absolute floor at
  sub-pN forces), with fewer Newton iterations.
"""
import numpy as np
import pytest

from afmcell.fe.indent import Problem
from afmcell.fe.newton import NewtonOptions, newton
from afmcell.fe.scenes import (DRIVER_SESSION3, SceneSpec, build_materials, build_mesh,
                                build_tip, simulate)
from afmcell.params import MEDIA


class _Cons:
    def __init__(self, n):
        self.free_mask = np.ones(n, dtype=bool)
        self.fixed = np.zeros(0, dtype=np.int64)

    def apply(self, R, data=None):
        pass


def _quadratic(H_true, H_tangent, b):
    """evaluate(u, mode) of E = u.H u / 2 - b.u whose 'tangent' is another matrix."""
    from afmcell.fe.newton import Evaluation

    def evaluate(u, mode):
        R = H_true @ u - b
        return Evaluation(0.5 * u @ H_true @ u - b @ u, R,
                          H_tangent.copy() if mode >= 2 else None, 0, 1.0, 1.0)
    return evaluate


def _factorize(A):
    return lambda r: np.linalg.solve(A, r)


@pytest.mark.parametrize("abort", [True, False])
def test_newton_stops_on_an_ascent_direction(abort):
    H = np.diag([1.0, 2.0])
    Ht = np.diag([1.0, -2.0])                 # indefinite: du is an ascent direction
    ev = _quadratic(H, Ht, np.array([0.0, 1.0]))
    calls = []

    def counted(u, mode):
        calls.append(mode)
        return ev(u, mode)
    u, e, st = newton(counted, np.zeros(2), _Cons(2), _factorize,
                      opts=NewtonOptions(atol=1e-12, ascent_abort=abort), matrix=lambda d: d)
    assert not st.converged
    if abort:
        assert st.reason == "ascent direction" and len(calls) == 1   # no trial evaluated
    else:
        assert st.reason == "line search failed" and len(calls) == 1 + NewtonOptions().ls_max
    # a definite tangent still converges (the check does not fire on descent)
    u, e, st = newton(_quadratic(H, H, np.array([1.0, 1.0])), np.zeros(2), _Cons(2),
                      _factorize, opts=NewtonOptions(atol=1e-12), matrix=lambda d: d)
    assert st.converged and np.allclose(u, [1.0, 0.5])


def test_repeated_tangent_evaluations_are_bit_identical_and_cached():
    spec = SceneSpec(t_c=30e-9, c0=MEDIA["cacl2"].c0, mesh="coarse", depth=10e-9, p=80e3)
    m = build_mesh(spec)
    pb = Problem(m, build_materials(spec), build_tip(spec), pressure=spec.p)
    pb.pressure.p = spec.p
    rng = np.random.default_rng(0)
    u = 1e-10 * rng.standard_normal(pb.asm.ndof)
    u[2 * m.node_sets["axis"]] = 0.0
    a = pb.evaluate(u, 2)
    other = pb.asm.timings.other
    n_kernel = other["assemble_mode2"]
    b = pb.evaluate(u.copy(), 2)              # same state, a new array: taken from the cache
    assert other["assemble_mode2"] == n_kernel and other["assemble_cached"] == 1
    assert a.energy == b.energy
    assert np.array_equal(a.R, b.R) and np.array_equal(a.data, b.data)
    assert a.R is not b.R and a.data is not b.data    # copies: callers modify them in place
    a.R[:] = 0.0
    assert np.array_equal(pb.evaluate(u, 2).R, b.R)
    # the diagonal for the penalty comes from the same cache, equal to a fresh assembly
    diag = pb.tangent_diag(u)
    assert np.array_equal(diag, pb.asm.assemble(u, 2).data[pb.asm.pattern.diag])
    # another turgor or another state: computed afresh
    pb.pressure.p = 0.5 * spec.p
    c = pb.evaluate(u, 2)
    assert other["assemble_mode2"] == n_kernel + 2 and c.energy != a.energy
    u2 = u.copy()
    u2[5] += 1e-12
    pb.evaluate(u2, 2)
    assert other["assemble_mode2"] == n_kernel + 3


def test_driver_settings_keep_the_curve():
    """Sphere scene, 30 nm CaCl2 capsule, into Stage III: the scenes' driver settings against
    the previous ones (Newton tangent, AL loop every increment, growth after <= 5 iterations)."""
    base = dict(t_c=30e-9, c0=MEDIA["cacl2"].c0, mesh="coarse", solver="scipy",
                depth=40e-9, steps=16)
    new = simulate(SceneSpec(**base), keep_u=False)
    old = simulate(SceneSpec(**base, extra={"indent": DRIVER_SESSION3}), keep_u=False)
    assert new.converged and old.converged
    assert new.depth.size == old.depth.size == 16
    # within 1e-3, or a few times Newton's absolute floor (atol 1e-16 N per dof) where the
    # Stage II force is a fraction of a pN: both runs are converged only to that
    atol = NewtonOptions().atol
    dF = np.abs(new.force - old.force)
    assert np.all(dF <= 1e-3 * np.abs(old.force) + 5 * atol), dF / np.abs(old.force)
    big = old.force > 1e-12                      # above 1 pN (Stage III here): 1e-5
    assert big.sum() >= 5 and np.all(dF[big] <= 1e-5 * old.force[big])
    assert new.newton_iterations < old.newton_iterations
