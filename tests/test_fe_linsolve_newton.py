"""Newton with chord (modified Newton) steps: same converged state, fewer factorisations.

A gel block (Table 1 capsule gel, v_w c0 = 2e-3) compressed homogeneously to 40 % between
permeable frictionless platens, in increments, solved with full Newton and with chord steps
reusing the last factorisation (across the Newton calls of the increments, as in the driver).
"""
import numpy as np
import pytest

from afmcell.fe.assembly import Assembler, Constraints
from afmcell.fe.linsolve import get_solver
from afmcell.fe.materials import Gel, MaterialTable
from afmcell.fe.mesh import flat_mesh
from afmcell.fe.newton import Evaluation, NewtonOptions, newton

H, W = 100e-9, 60e-9


def _run(chord: int, rate: float = 0.1, n_steps: int = 8, solver: str = "scipy"):
    m = flat_mesh([(H, 1)], W, 20e-9, grading=1.2, near_width=20e-9)
    gel = Gel(2e-3 / 3e-29)
    asm = Assembler(m, MaterialTable({1: gel}))
    X = m.nodes
    top = np.flatnonzero(np.isclose(X[:, 1], H))
    bot = np.flatnonzero(np.isclose(X[:, 1], 0.0))
    cons = Constraints(asm.pattern, np.concatenate([2 * m.node_sets["axis"], 2 * bot + 1,
                                                     2 * top + 1]))

    def evaluate(u, mode):
        a = asm.assemble(u, mode)
        return Evaluation(a.energy, a.R, a.data, a.status, a.jmin)

    opts = NewtonOptions(f_ref=gel.shear_modulus * np.pi * W ** 2, rtol=1e-10, atol=0.0,
                         maxit=40, chord=chord, chord_rate=rate)
    fac = get_solver(solver)
    u = np.zeros(asm.ndof)
    sts = []
    for k in range(1, n_steps + 1):
        # top platen moved; the interior starts from the affine guess in z and the last
        # lateral state
        u[1::2] = -0.4 * k / n_steps * X[:, 1]
        u, ev, st = newton(evaluate, u, cons, fac, opts=opts, matrix=asm.matrix)
        assert st.converged, st
        sts.append(st)
    return u, sts, fac


@pytest.mark.parametrize("solver", ["scipy", pytest.param("pardiso", marks=pytest.mark.skipif(
    "pardiso" not in __import__("afmcell.fe.linsolve", fromlist=["x"]).available(),
    reason="pypardiso is not installed"))])
def test_chord_steps_reach_the_same_state_with_fewer_factorisations(solver):
    u0, s0, f0 = _run(0, solver=solver)
    u1, s1, f1 = _run(3, solver=solver)
    scale = np.max(np.abs(u0))
    assert np.max(np.abs(u1 - u0)) <= 1e-7 * scale
    # full Newton: one factorisation per iteration, no chord step
    assert all(st.factorisations == st.iterations and st.chord_steps == 0 for st in s0)
    assert sum(st.factorisations for st in s0) == f0.stats["factorisations"]
    # chord: steps taken, each one an iteration that needed no factorisation
    n_chord = sum(st.chord_steps for st in s1)
    assert n_chord > 0
    assert all(st.factorisations + st.chord_steps == st.iterations for st in s1)
    assert f1.stats["factorisations"] < f0.stats["factorisations"]
    assert f1.stats["factorisations"] == sum(st.factorisations for st in s1)


def test_rejected_chord_steps_fall_back_to_newton():
    """A chord test nothing passes: every trial is rejected, Newton's path is unchanged."""
    u0, s0, _ = _run(0, n_steps=4)
    u1, s1, _ = _run(2, rate=1e-30, n_steps=4)
    assert np.array_equal(u0, u1)
    assert [st.iterations for st in s0] == [st.iterations for st in s1]
    assert sum(st.chord_steps for st in s1) == 0 and sum(st.chord_rejected for st in s1) > 0
