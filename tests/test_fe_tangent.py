"""Finite-difference check of the whole assembled tangent: elements + follower pressure + contact."""
import math

import numpy as np
import pytest

from afmcell.fe.contact import Tip
from afmcell.fe.indent import Problem
from afmcell.fe.materials import Gel, MaterialTable, NeoHookean
from afmcell.fe.mesh import flat_mesh, sphere_mesh


def _check(pb, u, rng, rel=1e-6):
    ev = pb.evaluate(u, 2)
    assert ev.status == 0
    Km = pb.asm.matrix(ev.data.copy())
    assert abs(Km - Km.T).max() <= 1e-9 * abs(Km).max()     # conservative: symmetric
    free = pb.cons.free_mask
    v = rng.normal(size=u.size) * free
    h = 1e-7 * np.abs(u).max()
    p, m = pb.evaluate(u + h * v, 1), pb.evaluate(u - h * v, 1)
    kv = (Km @ v) * free
    fd = (p.R - m.R) / (2 * h) * free
    assert np.linalg.norm(fd - kv) <= rel * np.linalg.norm(kv)
    dE = (p.energy - m.energy) / (2 * h)
    assert dE == pytest.approx(float(ev.R @ v), rel=rel)
    return ev


def _active_state(pb, mesh, depth, rng, amp):
    """A perturbed state with the tip pressed ``depth`` below the surface."""
    u = rng.normal(size=pb.asm.ndof) * amp
    u[2 * mesh.node_sets["axis"]] = 0.0
    pb.contact_on = True
    pb.contact.set_penalty(pb.tangent_diag(u))
    a = int(mesh.node_sets["apex"][0])
    pb.contact.z_apex = mesh.nodes[a, 1] - depth
    pb.contact.lam[:] = rng.uniform(0, 1, pb.contact.lam.size) * pb.contact.eps * depth * 0.1
    return u


def test_tangent_gel_block_with_contact_on_the_cap():
    rng = np.random.default_rng(5)
    m = flat_mesh([(60e-9, 1)], 120e-9, 3e-9, grading=1.3, near_width=15e-9)
    pb = Problem(m, MaterialTable({1: Gel(2e-3 / 3e-29)}), Tip(20e-9, math.radians(15)))
    u = _active_state(pb, m, 4e-9, rng, 1e-11)
    ev = _check(pb, u, rng)
    assert pb.contact.n_active >= 3 and ev.force > 0
    assert np.any(pb.contact.pres[pb.contact.pres > 0])


def test_tangent_gel_block_with_contact_on_the_flank():
    """Deep enough that the cone flank (kappa = 0) and the cap (kappa = 1/|x-c|) both act."""
    rng = np.random.default_rng(6)
    m = flat_mesh([(60e-9, 1)], 120e-9, 3e-9, grading=1.3, near_width=30e-9)
    pb = Problem(m, MaterialTable({1: Gel(1e-6 / 3e-29)}), Tip(10e-9, math.radians(30)))
    u = _active_state(pb, m, 12e-9, rng, 1e-11)
    _check(pb, u, rng)
    r_active = m.nodes[pb.contact.snodes[pb.contact.pres > 0], 0]
    assert r_active.max() > 10e-9 * math.cos(math.radians(30))


def test_tangent_cell_with_turgor_and_contact():
    """Sphere scene: envelope (neo-Hooke) + capsule (gel) + follower turgor + contact."""
    rng = np.random.default_rng(7)
    m = sphere_mesh(350e-9, 26e-9, 40e-9, h_near=6e-9, near_arc=30e-9, h_far=60e-9,
                    d_theta_max=0.3, n_e=2)
    mats = MaterialTable({0: NeoHookean(115e6, 0.3), 1: Gel(2e-3 / 3e-29)})
    pb = Problem(m, mats, Tip(20e-9, math.radians(15)), pressure=80e3)
    pb.pressure.p = 80e3
    u = _active_state(pb, m, 3e-9, rng, 1e-11)
    _check(pb, u, rng)


def test_tangent_with_axis_point_constraint_active():
    """The axis node's point constraint (apex pushed into the cap between Gauss points)."""
    rng = np.random.default_rng(8)
    m = flat_mesh([(60e-9, 1)], 120e-9, 6e-9, grading=1.3, near_width=15e-9)
    pb = Problem(m, MaterialTable({1: Gel(2e-3 / 3e-29)}), Tip(20e-9, math.radians(15)))
    u = _active_state(pb, m, 4e-9, rng, 1e-11)
    pb.contact.axis_lam = 1e-3 * pb.contact.axis_eps * 4e-9
    ev = _check(pb, u, rng)
    assert pb.contact.axis_node == int(m.node_sets["apex"][0])
    assert pb.contact.axis_t > 0                 # the point constraint is active
    # the tip force includes the axis reaction
    assert ev.force > pb.contact.axis_t


def test_tangent_cell_with_film_contact_on_the_envelope():
    """Sphere scene with the tip also pressing the envelope through a capsule film."""
    rng = np.random.default_rng(9)
    t_c = 12e-9
    m = sphere_mesh(350e-9, 26e-9, t_c, h_near=6e-9, near_arc=30e-9, h_far=60e-9,
                    d_theta_max=0.3, n_e=2, n_c=2)
    mats = MaterialTable({0: NeoHookean(115e6, 0.3), 1: Gel(2e-3 / 3e-29)})
    pb = Problem(m, mats, Tip(20e-9, math.radians(15)), pressure=80e3, film=2e-9)
    pb.pressure.p = 80e3
    u = _active_state(pb, m, t_c - 1e-9, rng, 1e-10)
    pb.set_tip(pb.contact.z_apex)
    pb.set_penalty(u)
    ev = _check(pb, u, rng)
    assert pb.film is not None and not pb.film_rigid
    assert pb.film.n_active >= 1 and pb.film_force() > 0
    assert ev.force > pb.film_force()           # the capsule's own contact adds to it
