"""Stage II/III fit end-to-end on synthetic data from a closed-form TEST forward model.

``toy`` is a test model, not physics: a Stage II rise ``A(N) (d/t_c)^2`` and, beyond a
smoothed ``t_c``, a Stage III spring whose slope mixes ``E_e`` and ``p`` and whose curvature
comes from ``p`` alone (``separable=True``) or is absent (one slope: ``p``, ``E_e`` degenerate).
"""
import math

import numpy as np
import pytest

from afmcell.fitting import refine, stage23
from afmcell.physics import brush

NOISE = 10e-12
TRUE = {"t_c": 300e-9, "N": 5e23, "p": 80e3, "E_e": 115e6}


def toy(params, d, separable=True):
    tc, N, p, E = params["t_c"], params["N"], params["p"], params["E_e"]
    w = 0.033 * tc
    ramp = w * np.logaddexp(0.0, (d - tc) / w)
    k1 = 2.6e-10 * E + 3.75e-7 * p
    k2 = 3.75 * p if separable else 0.0
    return 20e-12 * (N / 1e23) ** 1.2 * (d / tc) ** 2 + k1 * ramp + k2 * ramp ** 2


def toy_onslope(params, d):
    return toy(params, d, separable=False)


def data(seed, true=TRUE, model=toy, n=300, extra=150e-9, dl=None, noise=NOISE):
    rng = np.random.default_rng(seed)
    d = np.linspace(1e-9, true["t_c"] + extra, n)
    f = model(true, d) + noise * rng.standard_normal(n)
    if dl is not None:
        f = f + dl(d)
    return d, f


def test_recovers_all_four_when_separable():
    d, f = data(1)
    r = stage23.fit_stage23(d, f, toy, noise=NOISE, starts=3, seed=0, profile=True)
    for n, v in TRUE.items():
        pr = r.parameters[n]
        assert pr.status == "fitted", (n, pr.reason)
        assert abs(pr.value - v) < 4 * pr.stderr, (n, pr.value, pr.stderr)
        assert pr.stderr / v < 0.2
        prof = r.models["gel"]["profiles"][n]
        assert prof["status"] == "ok" and prof["lower"] < pr.value < prof["upper"]
    assert set(r.correlations) >= {"p|E_e", "t_c|N"}
    assert 0.7 < r.models["gel"]["redchi"] < 1.4
    k3 = r.models["gel"]["combinations"]["stage3_stiffness"]
    assert k3["unit"] == "N/m" and k3["value"] > 0 and k3["stderr"] < 0.1 * k3["value"]


def test_stderr_coverage_is_about_68_percent():
    hits, total = {n: 0 for n in ("t_c", "N", "p")}, 0
    for seed in range(120):
        d, f = data(100 + seed, n=120)
        r = stage23.fit_stage23(d, f, toy, noise=NOISE, starts=1, fix={"E_e": TRUE["E_e"]},
                                initial=TRUE, compare=False)
        total += 1
        for n in hits:
            pr = r.parameters[n]
            hits[n] += abs(pr.value - TRUE[n]) <= pr.stderr
    cover = {n: h / total for n, h in hits.items()}
    assert all(0.58 <= c <= 0.78 for c in cover.values()), cover


def test_one_slope_cannot_separate_p_and_E_e():
    d, f = data(2, model=toy_onslope)
    r = stage23.fit_stage23(d, f, toy_onslope, noise=NOISE, starts=3, seed=1)
    for n in ("p", "E_e"):
        pr = r.parameters[n]
        assert pr.status == "not_determinable" and pr.value is None
        assert "not separable from one Stage III slope" in pr.reason
        assert "--fix E_e=115MPa" in pr.reason
    assert r.parameters["t_c"].status == "fitted"
    k3 = r.models["gel"]["combinations"]["stage3_stiffness"]
    k_true = 2.6e-10 * TRUE["E_e"] + 3.75e-7 * TRUE["p"]
    assert k3["value"] == pytest.approx(k_true, rel=0.05)
    assert "Stage III stiffness" in r.parameters["p"].reason
    # fixing E_e (the option the reason names) makes p determinable and right
    r2 = stage23.fit_stage23(d, f, toy_onslope, noise=NOISE, starts=2, fix={"E_e": 115e6})
    assert r2.parameters["E_e"].status == "fixed"
    assert r2.parameters["p"].status == "fitted"
    assert r2.parameters["p"].value == pytest.approx(TRUE["p"], rel=0.1)


def test_n_within_the_noise_is_flagged():
    true = dict(TRUE, N=1.2e22)               # Stage II of ~1.6 pN, under 10 pN of noise
    for seed in (4, 5):
        d, f = data(seed, true=true)
        r = stage23.fit_stage23(d, f, toy, noise=NOISE, starts=2, fix={"E_e": 115e6},
                                profile=["N"])
        pr = r.parameters["N"]
        assert pr.status == "not_determinable" and "within the noise" in pr.reason, pr
        flags = r.models["gel"]["identifiability"]["N"]["flags"]
        assert "one_sided_profile" in flags or "stage2_within_noise" in flags
        assert "--fix N=" in pr.reason and "m^-3" in pr.reason
    assert "--fix N=" in pr.reason
    assert any("Stage II force peaks" in w for w in r.warnings)


def test_double_layer_is_superimposed():
    def dl(d):
        return 50e-12 * np.exp(-np.asarray(d) / 100e-9) * 0 + 200e-12 * np.exp(-(np.asarray(d) + 20e-9) / 100e-9)
    d, f = data(4, dl=dl)
    with_dl = stage23.fit_stage23(d, f, toy, noise=NOISE, starts=2, double_layer=dl,
                                  fix={"E_e": 115e6})
    assert with_dl.parameters["N"].value == pytest.approx(TRUE["N"], rel=0.1)
    assert with_dl.models["gel"]["redchi"] < 1.4
    without = stage23.fit_stage23(d, f, toy, noise=NOISE, starts=2, fix={"E_e": 115e6})
    assert without.models["gel"]["redchi"] > 1.5 or abs(
        without.parameters["N"].value / TRUE["N"] - 1) > 0.1


def test_priors_and_fix_validation():
    d, f = data(5)
    r = stage23.fit_stage23(d, f, toy, noise=NOISE, starts=2, priors={"p": (60e3, 100e3)})
    assert 60e3 <= r.best["p"] <= 100e3
    assert r.models["gel"]["box"]["p"][:2] == [60e3, 100e3]
    from afmcell.errors import ParameterError
    with pytest.raises(ParameterError):
        stage23.fit_stage23(d, f, toy, noise=NOISE, fix={"E_e": 1e12})
    with pytest.raises(ParameterError):
        stage23.fit_stage23(d, f, toy, noise=NOISE, priors={"p": (1.0, 2.0)})


def test_multistart_escapes_a_bad_initial_guess():
    d, f = data(6)
    bad = {"t_c": 580e-9, "N": 1.2e22, "p": 2e3, "E_e": 6e6}
    r = stage23.fit_stage23(d, f, toy, noise=NOISE, starts=6, seed=3, initial=bad)
    assert r.best["t_c"] == pytest.approx(TRUE["t_c"], rel=0.05)
    chis = [s["chisqr"] for s in r.models["gel"]["starts"]]
    assert chis == sorted(chis) and r.models["gel"]["chisqr"] == chis[0]


def test_model_comparison_prefers_the_generating_model():
    R_t = 20e-9
    d = np.linspace(1e-9, 250e-9, 200)
    rng = np.random.default_rng(7)
    L0, G = 300e-9, 3e16
    f = brush.adg_force_indentation(d, R_t, L0, G) + NOISE * rng.standard_normal(d.size)
    best = dict(TRUE, t_c=260e-9)
    out = stage23.compare_stage2(d, f, NOISE, best, gel_model=lambda dd: toy(best, dd),
                                 other={"R_t": R_t})
    assert out["comparison"]["preferred_aic"] == "brush"
    assert out["brush"]["L0"] == pytest.approx(L0, rel=0.05)
    assert out["brush"]["Gamma"] == pytest.approx(G, rel=0.15)
    assert out["brush"]["validity"]["fraction_in_range"] > 0.5
    assert out["hertz"]["valid"] is False
    # gel-generated data: the gel wins, and the Hertz modulus is the exact linear fit
    d2, f2 = data(8)
    r = stage23.fit_stage23(d2, f2, toy, noise=NOISE, starts=2, fix={"E_e": 115e6},
                            hertz=lambda dd, E: 16 / 9 * E * math.sqrt(R_t) * np.asarray(dd) ** 1.5)
    assert r.models["comparison"]["preferred_aic"] == "gel"
    h = r.models["hertz"]
    assert h["valid"] and h["E_app"] > 0 and h["E_app_stderr"] > 0


def test_noise_from_baseline_ignores_tilt():
    rng = np.random.default_rng(9)
    x = np.linspace(0, 1e-6, 2000)
    f = 3e-12 + 2e-5 * x + 7e-12 * rng.standard_normal(x.size)
    assert stage23.noise_from_baseline(x, f) == pytest.approx(7e-12, rel=0.06)


def test_result_feeds_the_json_contract():
    from afmcell.fitting.results import FitResult
    d, f = data(10)
    r = stage23.fit_stage23(d, f, toy, noise=NOISE, starts=1)
    fr = FitResult(input={}, versions={}, settings={}, **r.fit_parts())
    js = fr.to_json()
    back = FitResult.from_dict(__import__("json").loads(js))
    assert set(back.parameters) == {"t_c", "N", "p", "E_e"}
    assert back.parameters["t_c"].unit == "m"


def _toy_surrogate(nodes, u_nodes, **kw):
    """A cubic table of ``toy`` over the (t_c, N, p, E_e) box; ``nodes`` = (t_c, others),
    ``u_nodes`` = (geometric points in u < 0.7, linear points in 0.7..1.6)."""
    from afmcell.fitting import surrogate as S
    n_t, n_o = nodes
    axes = [S.Axis("t_c", 200e-9, 400e-9, n_t), S.Axis("N", 1e23, 1e25, n_o, "log"),
            S.Axis("p", 2e4, 3e5, n_o, "log"), S.Axis("E_e", 2e7, 5e8, n_o, "log")]
    u = S.Axis.graded("u", np.concatenate([np.geomspace(0.01, 0.7, u_nodes[0]),
                                           np.linspace(0.7, 1.6, u_nodes[1])]), "log")
    sur = S.build(toy, axes, u, reduction=S.Reduction([a.name for a in axes], depth_scale="t_c"),
                  **kw)
    return sur, axes


def test_fit_through_a_surrogate_of_the_forward_model():
    # the acceptance path in miniature: data from the forward model, fitted via its table
    sur, axes = _toy_surrogate((6, 5), (16, 61), stages={"II": (0, 0.95), "III": (0.95, 2)})
    from afmcell.fitting.surrogate_store import check
    rep = check(sur, toy, 10, seed=5)
    assert rep.passes(0.02), rep.stages
    box = {a.name: (a.lo, a.hi, a.scale) for a in axes}
    d, f = data(11)
    r = stage23.fit_stage23(d, f, stage23.surrogate_model(sur), noise=NOISE, box=box, starts=2)
    for n, v in TRUE.items():
        pr = r.parameters[n]
        assert pr.status == "fitted" and abs(pr.value / v - 1) < 0.05, (n, pr)


@pytest.mark.bench
def test_bench_fit_time_through_a_4d_surrogate():
    import time
    sur, axes = _toy_surrogate((6, 5), (16, 61))
    model = stage23.surrogate_model(sur)
    d, f = data(12)
    model(TRUE, d)
    batches = []                       # best of 5 batches: the machine is shared
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(50):
            model(TRUE, d)
        batches.append((time.perf_counter() - t0) / 50)
    t_eval = min(batches)
    box = {a.name: (a.lo, a.hi, a.scale) for a in axes}
    for starts, prof in ((1, False), (4, False), (4, True)):
        t0 = time.perf_counter()
        r = stage23.fit_stage23(d, f, model, noise=NOISE, box=box, starts=starts, profile=prof)
        dt = time.perf_counter() - t0
        print(f"4-D cubic surrogate: {1e3 * t_eval:.3f} ms per 300-point curve; fit with "
              f"{starts} start(s), profile={prof}: {dt:.2f} s, nfev {r.models['gel']['nfev']}")
    assert t_eval < 1e-3


def test_fit_at_the_box_edge_of_a_strict_model():
    # a model that refuses anything outside the box (as a surrogate does): the optimum on the
    # edge must still get a covariance (one-sided differences), never an exception
    from afmcell.errors import ParameterError
    box = {"t_c": (50e-9, 600e-9, "lin"), "N": (1e22, 1e27, "log"),
           "p": (1e3, 5e5, "log"), "E_e": (5e6, 5e8, "log")}

    def strict(params, d):
        for n, (lo, hi, _) in box.items():
            if not lo * (1 - 1e-12) <= params[n] <= hi * (1 + 1e-12):
                raise ParameterError(f"{n} outside the box")
        return toy(params, d)
    true = dict(TRUE, N=1e22)
    d, f = data(13, true=true)
    r = stage23.fit_stage23(d, f, strict, noise=NOISE, starts=2, fix={"E_e": 115e6}, initial=true)
    assert r.parameters["t_c"].status == "fitted"
    assert r.parameters["t_c"].value == pytest.approx(TRUE["t_c"], rel=0.02)
    with pytest.raises(ParameterError, match="other_params"):
        stage23.fit_stage23(d, f, strict, noise=NOISE, fix={"R": 3e-7})


@pytest.mark.slow
def test_recovery_campaign_over_the_box():
    # acceptance 1 in miniature, on the TEST model: 60 random box points, noise 5-20 pN
    rng = np.random.default_rng(2024)
    errs = {n: [] for n in TRUE}
    hits = {n: 0 for n in TRUE}
    flagged = 0
    n_cases = 60
    for i in range(n_cases):
        true = {"t_c": rng.uniform(150e-9, 500e-9), "N": 10 ** rng.uniform(22.8, 23.9),
                "p": 10 ** rng.uniform(4.3, 5.5), "E_e": 10 ** rng.uniform(7.3, 8.5)}
        noise = rng.uniform(5e-12, 20e-12)
        d, f = data(1000 + i, true=true, noise=noise)
        r = stage23.fit_stage23(d, f, toy, noise=noise, starts=3, seed=i, compare=False)
        for n in TRUE:
            pr = r.parameters[n]
            if pr.status != "fitted":
                flagged += 1
                continue
            errs[n].append(abs(pr.value / true[n] - 1))
            hits[n] += abs(pr.value - true[n]) <= pr.stderr
    med = {n: float(np.median(v)) for n, v in errs.items()}
    cover = {n: hits[n] / max(len(errs[n]), 1) for n in TRUE}
    print("median relative error", med, "coverage", cover, "flagged", flagged)
    assert med["t_c"] < 0.05 and med["N"] < 0.2 and med["p"] < 0.1 and med["E_e"] < 0.1
    assert all(0.6 <= c <= 0.76 for c in cover.values()), cover


def test_refine_polishes_a_surrogate_optimum_with_the_forward_model():
    sur, axes = _toy_surrogate((5, 4), (12, 31))
    box = {a.name: (a.lo, a.hi, a.scale) for a in axes}
    d, f = data(14)
    first = stage23.fit_stage23(d, f, stage23.surrogate_model(sur), noise=NOISE, box=box,
                                starts=2, compare=False)
    ref = refine.refine_stage23(d, f, first, toy, noise=NOISE, box=box)
    delta = ref.models["refine"]["delta"]
    assert set(delta) == set(TRUE)
    assert ref.models["refine"]["chisqr_refined"] <= ref.models["refine"]["chisqr_surrogate"] + 1e-6
    for n, v in TRUE.items():     # the refined fit is at least as close to the truth
        assert abs(ref.parameters[n].value / v - 1) <= abs(first.parameters[n].value / v - 1) + 0.01


def _shifted_data(seed, shift, true=TRUE, n=300, model=toy):
    """Depths measured from a contact estimate ``shift`` late: the true depth is d + shift."""
    rng = np.random.default_rng(seed)
    d = np.linspace(1e-9, true["t_c"] + 150e-9 - shift, n)
    return d, model(true, d + shift) + NOISE * rng.standard_normal(n)


def toy_fixed_onset(params, d):
    """``toy`` with a transition 10 nm wide whatever t_c (the toy's own width, 3.3 % of t_c,
    would tell t_c from the shape of the onset alone)."""
    tc, N, p, E = params["t_c"], params["N"], params["p"], params["E_e"]
    w = 10e-9
    ramp = w * np.logaddexp(0.0, (d - tc) / w)
    return (20e-12 * (N / 1e23) ** 1.2 * (d / tc) ** 2 + (2.6e-10 * E + 3.75e-7 * p) * ramp
            + 3.75 * p * ramp ** 2)


def test_contact_shift_is_fitted_and_its_error_reaches_t_c():
    """A contact estimated 6 nm late with a 4 nm standard error: without the shift t_c comes
    out 6 nm thin (many of its standard errors); with it t_c is within its (larger) error,
    and the shift itself is found."""
    d, f = _shifted_data(11, 6e-9)
    fixed = {"E_e": TRUE["E_e"]}
    r0 = stage23.fit_stage23(d, f, toy, noise=NOISE, starts=2, seed=0, fix=fixed, compare=False)
    t0 = r0.parameters["t_c"]
    assert abs(t0.value - (TRUE["t_c"] - 6e-9)) < 2e-9 and abs(t0.value - TRUE["t_c"]) > \
        3 * t0.stderr
    r = stage23.fit_stage23(d, f, toy, noise=NOISE, starts=2, seed=0, fix=fixed, compare=False,
                            contact={"sigma": 4e-9})
    tc, cs = r.parameters["t_c"], r.models["gel"]["contact_shift"]
    assert tc.status == "fitted" and abs(tc.value - TRUE["t_c"]) < 2.5 * tc.stderr
    assert tc.stderr > 2 * t0.stderr
    assert cs["unit"] == "m" and abs(cs["value"] - 6e-9) < 2.5 * cs["stderr"]
    assert "dx" not in r.parameters and "dx" not in r.models["gel"]["identifiability"]


def test_unresolved_contact_leaves_t_c_undetermined_when_stage2_is_in_the_noise():
    """The contact taken at the onset of measurable force (a uniform range behind it) and a
    Stage II below the noise: t_c and the contact trade off along the Stage III onset, so t_c
    is not determinable; the Stage III spring is still read."""
    weak = dict(TRUE, N=1.2e22)               # Stage II: 20 pN (1.2e22/1e23)^1.2 = 1.6 pN
    d, f = _shifted_data(12, 120e-9, true=weak, model=toy_fixed_onset)
    r = stage23.fit_stage23(d, f, toy_fixed_onset, noise=NOISE, starts=3, seed=0,
                            fix={"E_e": TRUE["E_e"]}, compare=False,
                            contact={"lo": 0.0, "hi": 400e-9})
    tc = r.parameters["t_c"]
    assert tc.status == "not_determinable" and "contact" in tc.reason
    assert abs(r.correlations["t_c|dx"]) > 0.95
    assert r.parameters["p"].status == "fitted"
    assert abs(r.parameters["p"].value / TRUE["p"] - 1) < 0.1


def test_n_at_the_box_bound_blocks_t_c_only_without_a_measured_contact():
    """_bounds: N at the top of the fit box (1e27) makes N not determinable; without a
    measured contact t_c rests on the Stage II shape N scales, so it is flagged too (an
    analytic stand-in curve gave t_c 59 +- 4 nm for 152 nm that way); with a measured contact
    (Stage I) t_c stays fitted."""
    from types import SimpleNamespace
    from afmcell.fitting._verdicts import _bounds
    from afmcell.fitting.results import ParamResult
    from afmcell.fitting.stage23 import DEFAULT_BOX
    best = {"t_c": 150e-9, "N": DEFAULT_BOX["N"][1], "p": 8e4, "E_e": 1.15e8}
    params = {n: ParamResult(n, v, "", "fitted", stderr=0.01 * v) for n, v in best.items()}
    model = SimpleNamespace(base={"R": 350e-9, "t_e": 26e-9}, s_max=0.3)
    free = _bounds(params, best, {}, {}, model, contact_measured=False)
    assert free["N"].status == "not_determinable" and "bound" in free["N"].reason
    assert free["t_c"].status == "not_determinable" and "--fix t_c" in free["t_c"].reason
    assert free["p"].status == free["E_e"].status == "fitted"
    kept = _bounds(params, best, {}, {}, model, contact_measured=True)
    assert kept["N"].status == "not_determinable" and kept["t_c"].status == "fitted"
    inside = _bounds(params, dict(best, N=3e24), {}, {}, model, contact_measured=False)
    assert inside["t_c"].status == "fitted" and inside["N"].status == "fitted"


def test_t_c_at_the_box_bound_blocks_n():
    """_bounds: t_c pinned at the bottom of the fit box (50 nm) leaves N whatever that pin
    needs (session 12, with E_e fixed: t_c at 50 nm, N 8.6e24 reported at z 2.5 against a
    true 9.5e22), so N is not determinable too, whether or not the contact is measured; a
    fixed t_c or one inside the box leaves N fitted."""
    from types import SimpleNamespace
    from afmcell.fitting._verdicts import _bounds
    from afmcell.fitting.results import ParamResult
    from afmcell.fitting.stage23 import DEFAULT_BOX
    best = {"t_c": DEFAULT_BOX["t_c"][0], "N": 8.6e24, "p": 8e4, "E_e": 1.15e8}
    params = {n: ParamResult(n, v, "", "fitted", stderr=0.01 * v) for n, v in best.items()}
    model = SimpleNamespace(base={"R": 350e-9, "t_e": 26e-9}, s_max=0.3)
    for measured in (True, False):
        out = _bounds(params, best, {}, {}, model, contact_measured=measured)
        assert out["t_c"].status == "not_determinable" and "bound" in out["t_c"].reason
        assert out["N"].status == "not_determinable" and "t_c" in out["N"].reason
        assert "--fix t_c" in out["N"].reason
        assert out["p"].status == out["E_e"].status == "fitted"
    fixed = dict(params, t_c=ParamResult("t_c", best["t_c"], "", "fixed"))
    out = _bounds(fixed, best, {}, {"t_c": best["t_c"]}, model)
    assert out["N"].status == "fitted"
    inside = _bounds(params, dict(best, t_c=150e-9), {}, {}, model)
    assert inside["N"].status == "fitted"


def toy_contact(params, d):
    """``toy_fixed_onset`` with no force before contact (depth < 0), as the cell model."""
    return toy_fixed_onset(params, np.clip(d, 0.0, None))


def _tail_data(seed, *, shift, A, lam=100e-9, true=TRUE, n=400):
    """Depths from an onset of force ``shift`` before the true contact (the double layer's
    tail, ``A exp(-h/lam)``, rises first), from 150 nm before that onset: true depth d - shift."""
    rng = np.random.default_rng(seed)
    d = np.linspace(-150e-9, true["t_c"] + 150e-9 + shift, n)
    z = d - shift
    f = toy_contact(true, z) + A * np.exp(-np.clip(-z, 0.0, None) / lam)
    return d, f + NOISE * rng.standard_normal(n)


def test_free_double_layer_finds_the_contact_behind_its_tail():
    """A curve whose Stage I was not segmented: the double layer's tail (150 pN at contact,
    lambda_D = 100 nm) rises before the capsule does and the onset of force lies 100 nm before
    the contact. Without the double layer the fit reads the tail as capsule (chi^2 worse by
    far more than the parameter count, t_c off); with it free (``double_layer_free``) the
    amplitude, the contact (dx = -100 nm) and t_c come back within 3 standard errors."""
    d, f = _tail_data(21, shift=100e-9, A=150e-12)
    fix = {"E_e": TRUE["E_e"], "p": TRUE["p"]}
    kw = dict(noise=NOISE, starts=4, seed=0, fix=fix, compare=False)
    r0 = stage23.fit_stage23(d, f, toy_contact, contact={"lo": -300e-9, "hi": 400e-9}, **kw)
    r = stage23.fit_stage23(d, f, toy_contact, contact={"lo": -300e-9, "hi": 400e-9},
                            double_layer_free={"decay": 100e-9, "max": 400e-12}, **kw)
    g0, g = r0.models["gel"], r.models["gel"]
    assert g0["chisqr"] - g["chisqr"] > 50 and g0["double_layer_joint"] is None
    j, cs, tc = g["double_layer_joint"], g["contact_shift"], r.parameters["t_c"]
    assert abs(j["force_at_contact"] - 150e-12) < 3 * j["stderr"] < 30e-12
    assert abs(cs["value"] + 100e-9) < 3 * cs["stderr"] < 15e-9
    assert tc.status == "fitted" and abs(tc.value - TRUE["t_c"]) < 3 * tc.stderr
    assert "A_dl" not in r.parameters and "A_dl" not in g["identifiability"]
    t0 = r0.parameters["t_c"]
    assert t0.value is None or abs(t0.value - TRUE["t_c"]) > 3 * (t0.stderr or 0) + 10e-9


def test_free_double_layer_stays_at_zero_without_one():
    """The same curve without a double layer: the free amplitude is within 3 standard errors
    of zero (the pipeline then reports no sigma_c from it) and t_c is as without it."""
    d, f = _tail_data(22, shift=0.0, A=0.0)
    fix = {"E_e": TRUE["E_e"], "p": TRUE["p"]}
    r = stage23.fit_stage23(d, f, toy_contact, noise=NOISE, starts=4, seed=0, fix=fix,
                            compare=False, contact={"lo": -300e-9, "hi": 400e-9},
                            double_layer_free={"decay": 100e-9, "max": 400e-12})
    j, tc = r.models["gel"]["double_layer_joint"], r.parameters["t_c"]
    assert j["force_at_contact"] < 3 * j["stderr"]
    assert tc.status == "fitted" and abs(tc.value - TRUE["t_c"]) < 3 * tc.stderr


def test_a_bound_hitter_already_not_determined_still_blocks_its_partner():
    """_bounds: E_e at its bound with a verdict already given (a large error) leaves p to absorb
    the Stage III slope, so p is not reported (a real JPK cell curve got p "fitted" at 92 +-
    34 kPa that way); p at its upper bound blocks E_e the same way; p at its lower bound does
    not (the turgor's part of the stiffness vanishes there and the slope fixes E_e)."""
    from types import SimpleNamespace
    from afmcell.fitting._verdicts import _bounds
    from afmcell.fitting.results import ParamResult
    model = SimpleNamespace(base={"R": 350e-9, "t_e": 26e-9}, s_max=0.3)

    def params(best, nd):
        return {n: (ParamResult(n, None, "", "not_determinable", reason="large error")
                    if n == nd else ParamResult(n, v, "", "fitted", stderr=0.01 * v))
                for n, v in best.items()}
    best = {"t_c": 150e-9, "N": 3e24, "p": 9e4, "E_e": 5e6}
    out = _bounds(params(best, "E_e"), best, {}, {}, model)
    assert out["p"].status == "not_determinable" and "compensates" in out["p"].reason
    assert out["E_e"].reason == "large error"
    best = {"t_c": 150e-9, "N": 3e24, "p": 5e5, "E_e": 2e8}
    out = _bounds(params(best, "p"), best, {}, {}, model)
    assert out["E_e"].status == "not_determinable"
    best = {"t_c": 150e-9, "N": 3e24, "p": 1e3, "E_e": 2e8}
    out = _bounds(params(best, "p"), best, {}, {}, model)
    assert out["E_e"].status == "fitted"
    assert out["t_c"].status == out["N"].status == "fitted"


def test_systematic_scale_is_marginalised_in_closed_form():
    """A model ``s A g(d) + k d`` with a relative scale ``s`` known to ``sigma``: the marginal
    variance of ``A`` is its noise variance plus ``(A sigma)^2`` (``s`` and ``A`` enter as a
    product), ``k``'s is unchanged where ``g`` is orthogonal to it, and the data leave ``s``
    its prior width; without ``systematic`` the covariance is the Jacobian's."""
    from afmcell.fitting import identify
    from afmcell.fitting.identify import marginal_covariance as _marginal_covariance
    d = np.linspace(0.0, 1.0, 60)
    g = d ** 2
    noise, A, k, sigma = 0.05, 2.0, 0.7, 0.03

    def resid_q(q, extra=None):
        s = (extra or {}).get("capsule_scale", 1.0)
        return (A * g + k * d - (s * q["A"] * g + q["k"] * d)) / noise

    qv = np.array([A, k])
    J = identify.jacobian(lambda z: resid_q(dict(zip(["A", "k"], z))), qv, rel_step=1e-6)
    cov0 = identify.covariance_from_jacobian(J)
    cov, rep = _marginal_covariance(J, resid_q, qv, ["A", "k"], {"capsule_scale": sigma})
    # closed form: the information of (A, k) less the prior-weighted scale direction
    G = np.column_stack([g, d]) / noise
    M = G.T @ G
    u = (A * g / noise) @ G
    expect = np.linalg.inv(M - np.outer(u, u) / (1 / sigma ** 2 + (A * g / noise) @ (A * g / noise)))
    assert np.allclose(cov, expect, rtol=1e-5)
    assert cov[0, 0] > cov0[0, 0] + 0.9 * (A * sigma) ** 2
    assert rep["capsule_scale"]["posterior_sigma"] == pytest.approx(sigma, rel=1e-6)
    same, rep0 = _marginal_covariance(J, resid_q, qv, ["A", "k"], None)
    assert np.array_equal(same, cov0) and rep0 == {}


def test_systematic_tilt_is_marginalised_about_zero():
    """A ``*_tilt`` nuisance is taken at 0, not 1: for a model ``A g(d) exp(t x(d)) + k d`` its
    Jacobian column is ``A g x`` (at t = 1 it would carry a factor e^x), so the marginal is
    the closed form with that column."""
    from afmcell.fitting import identify
    from afmcell.fitting.identify import marginal_covariance as _marginal_covariance
    d = np.linspace(0.02, 1.0, 50)
    g, x = d ** 2, np.log(d)
    noise, A, k, sigma = 0.05, 2.0, 0.7, 0.05

    def resid_q(q, extra=None):
        t = (extra or {}).get("capsule_tilt", 0.0)
        return (A * g + k * d - (q["A"] * g * np.exp(t * x) + q["k"] * d)) / noise

    qv = np.array([A, k])
    J = identify.jacobian(lambda z: resid_q(dict(zip(["A", "k"], z))), qv, rel_step=1e-6)
    cov, rep = _marginal_covariance(J, resid_q, qv, ["A", "k"], {"capsule_tilt": sigma})
    G = np.column_stack([g, d]) / noise
    c = A * g * x / noise
    u = G.T @ c
    expect = np.linalg.inv(G.T @ G - np.outer(u, u) / (1 / sigma ** 2 + c @ c))
    assert np.allclose(cov, expect, rtol=1e-5)
    assert rep["capsule_tilt"]["posterior_sigma"] < sigma      # the data constrain a tilt


def test_held_parameter_is_marginalised_in_its_logarithm():
    """A held physical parameter ``{"sigma_ln": s, "at": E0}`` (no Stage III: p and E_e at
    Table 1's values): for a model ``A g(d) + k d + c / E`` its Jacobian column is the
    derivative in ``ln E`` at ``E0``, ``-c/E0``, not in ``E`` (a factor ``E0`` apart), so the
    marginal is the closed form with that column; the report records where it was held."""
    from afmcell.fitting import identify
    d = np.linspace(0.02, 1.0, 50)
    g = d ** 2
    noise, A, k, c, E0, s = 0.05, 2.0, 0.7, 3e7, 1.15e8, 1.15

    def resid_q(q, extra=None):
        E = (extra or {}).get("E_e", E0)
        return (A * g + k * d + c / E0 * d - (q["A"] * g + q["k"] * d + c / E * d)) / noise

    qv = np.array([A, k])
    J = identify.jacobian(lambda z: resid_q(dict(zip(["A", "k"], z))), qv, rel_step=1e-6)
    cov, rep = identify.marginal_covariance(J, resid_q, qv, ["A", "k"],
                                            {"E_e": {"sigma_ln": s, "at": E0}})
    G = np.column_stack([g, d]) / noise
    col = (c / E0) * d / noise          # d r / d ln E: r grows by (c/E) dlnE d / noise
    u = G.T @ col
    expect = np.linalg.inv(G.T @ G - np.outer(u, u) / (1 / s ** 2 + col @ col))
    assert np.allclose(cov, expect, rtol=1e-4)
    assert cov[1, 1] > 2 * identify.covariance_from_jacobian(J)[1, 1]
    assert rep["E_e"]["held_at"] == E0 and rep["E_e"]["scale"] == "ln"
    assert rep["E_e"]["prior_sigma"] == s


def test_free_double_layer_prior_holds_an_amplitude_the_data_do_not_tell():
    """``double_layer_free["prior"] = (mean, sigma)``: a Gaussian prior on the amplitude (the
    short Debye length's force at contact under an unresolved Stage I, _stage23_fit). On a
    curve with no double layer and a 0.5 nm decay (a step at the contact, which the toy's
    capsule start hides) a tight prior at 5 pN holds the amplitude there and one at zero holds
    it at zero, with t_c back at the truth; a prior with no width or a mean outside the box is
    a ParameterError."""
    d, f = _tail_data(23, shift=0.0, A=0.0)
    fix = {"E_e": TRUE["E_e"], "p": TRUE["p"]}
    kw = dict(noise=NOISE, starts=3, seed=0, fix=fix, compare=False,
              contact={"lo": -50e-9, "hi": 200e-9})
    tight = stage23.fit_stage23(d, f, toy_contact, double_layer_free={
        "decay": 0.5e-9, "max": 100e-12, "prior": (5e-12, 0.2e-12)}, **kw)
    j = tight.models["gel"]["double_layer_joint"]
    assert abs(j["force_at_contact"] - 5e-12) < 0.2e-12 and j["stderr"] < 0.25e-12
    # without a prior the data take 4.8 +- 1.4 pN here (a step at the contact and a capsule
    # 19 nm thinner: the valley the prior is for); a tight prior at zero holds it at zero
    free = stage23.fit_stage23(d, f, toy_contact, double_layer_free={
        "decay": 0.5e-9, "max": 100e-12}, **kw)
    assert free.models["gel"]["double_layer_joint"]["force_at_contact"] > 3e-12
    zero = stage23.fit_stage23(d, f, toy_contact, double_layer_free={
        "decay": 0.5e-9, "max": 100e-12, "prior": (0.0, 0.2e-12)}, **kw)
    assert zero.models["gel"]["double_layer_joint"]["force_at_contact"] < 0.2e-12
    assert abs(zero.parameters["t_c"].value - TRUE["t_c"]) < 3 * zero.parameters["t_c"].stderr
    from afmcell.errors import ParameterError
    for bad in ((5e-12, 0.0), (200e-12, 1e-12), (5e-12,)):
        with pytest.raises(ParameterError):
            stage23.fit_stage23(d, f, toy_contact, double_layer_free={
                "decay": 0.5e-9, "max": 100e-12, "prior": bad}, **kw)


def test_double_layer_level_error_is_carried_by_n():
    """``double_layer_level`` with the ``systematic`` nuisance ``double_layer_scale``: the
    Stage I fit's error on the double layer's force at contact (constant under the contact) is
    carried into N's error, and N's optimum does not move. Checked against an independent
    slow computation: refitting with the level moved by +-1 % gives dN/ds, and the marginal
    variance must be se0^2 + (dN/ds sigma_s)^2, sigma_s the scale's error the data leave."""
    level, s_rel = 250e-12, 0.02
    d, f = data(31, dl=lambda dd: np.full_like(dd, level))
    kw = dict(noise=NOISE, starts=1, initial=TRUE, fix={"E_e": TRUE["E_e"], "p": TRUE["p"]},
              compare=False)

    def fit(lvl, systematic=None):
        return stage23.fit_stage23(d, f, toy, double_layer=lambda dd: np.full_like(dd, lvl),
                                   double_layer_level=lvl, systematic=systematic, **kw)
    r0 = fit(level)
    rm = fit(level, {"double_layer_scale": s_rel})
    n0, nm = r0.parameters["N"], rm.parameters["N"]
    assert nm.value == pytest.approx(n0.value, rel=1e-9)
    rep = rm.models["gel"]["systematic"]["double_layer_scale"]
    assert rep["prior_sigma"] == s_rel and rep["posterior_sigma"] <= s_rel
    lo, hi = fit(level * 0.99).best["N"], fit(level * 1.01).best["N"]
    dn_ds = (hi - lo) / 0.02
    # Var(N) = E[Var(N | s)] + Var(E[N | s]): the conditional error plus the shift of the
    # optimum with s times the scale's error left by the data
    shift = dn_ds * rep["posterior_sigma"]
    assert abs(shift) > 0.5 * n0.stderr                # the level matters here
    assert nm.stderr == pytest.approx(math.hypot(n0.stderr, shift), rel=0.1)


def test_free_double_layer_baseline_recovers_the_amplitude_under_a_residual_baseline():
    """``double_layer_free["baseline"] = (offset, tilt)`` ranges: a residual offset and tilt
    (-8 pN at the contact, +15 pN per um of separation, the preprocessing's baseline having
    taken part of a 100 nm tail) fitted beside the amplitude. Without them the 150 pN
    amplitude comes out more than 3 errors off; with them within 3, the residual recorded;
    a range that is not positive is a ParameterError."""
    from afmcell.errors import ParameterError
    d, f = _tail_data(24, shift=100e-9, A=150e-12)
    h = -(d - 100e-9)                       # separation from the true contact
    f = f + (-8e-12 + 15e-12 / 1e-6 * h)
    fix = {"E_e": TRUE["E_e"], "p": TRUE["p"]}
    kw = dict(noise=NOISE, starts=4, seed=0, fix=fix, compare=False,
              contact={"lo": -300e-9, "hi": 400e-9})
    spec = {"decay": 100e-9, "max": 400e-12}
    j0 = stage23.fit_stage23(d, f, toy_contact, double_layer_free=spec,
                             **kw).models["gel"]["double_layer_joint"]
    assert abs(j0["force_at_contact"] - 150e-12) > 3 * j0["stderr"]
    r = stage23.fit_stage23(d, f, toy_contact, double_layer_free={
        **spec, "baseline": (100e-12, 100e-12 / 1e-6)}, **kw)
    j = r.models["gel"]["double_layer_joint"]
    assert abs(j["force_at_contact"] - 150e-12) < 3 * j["stderr"]
    b = j["baseline"]
    assert abs(b["at_contact"] + 8e-12) < 3 * b["at_contact_stderr"]
    assert abs(b["tilt"] - 15e-6) < 3 * b["tilt_stderr"]
    assert "B0_dl" not in r.parameters and "B0_dl" not in r.models["gel"]["identifiability"]
    for bad in ((0.0, 1.0), (1e-12,), (1e-12, -1.0)):
        with pytest.raises(ParameterError):
            stage23.fit_stage23(d, f, toy_contact, double_layer_free={**spec, "baseline": bad},
                                **kw)



def test_unmeasured_contact_gives_t_c_the_valley_profile_error():
    """A contact taken as a uniform range and a weak Stage II (about 5x the noise): t_c sits on
    its valley with the contact shift, so its error is the profile's half-width along that
    valley (valley.t_c_error), never below the Jacobian's. The valley walk's interval is
    checked against lmfit's profile (profile_interval, an independent implementation: every
    other parameter re-fitted by lmfit at each step)."""
    cell = dict(TRUE, N=3e23)
    d, f = _shifted_data(21, 120e-9, true=cell, model=toy_fixed_onset)
    kw = dict(noise=NOISE, starts=3, seed=0, fix={"E_e": TRUE["E_e"]}, compare=False,
              contact={"lo": 0.0, "hi": 400e-9})
    r = stage23.fit_stage23(d, f, toy_fixed_onset, **kw)
    tc, entry = r.parameters["t_c"], r.models["gel"]["profiles"]["t_c"]
    assert tc.status == "fitted" and entry["method"] == "valley"
    assert abs(r.correlations["t_c|dx"]) > 0.99
    assert tc.stderr >= entry["jacobian_stderr"]
    assert tc.stderr == pytest.approx(0.5 * (entry["upper"] - entry["lower"]), rel=1e-9)
    ref = stage23.fit_stage23(d, f, toy_fixed_onset, profile=["t_c"], **kw)
    prof = ref.models["gel"]["profiles"]["t_c"]
    assert "method" not in prof and prof["status"] == "ok"      # lmfit's, not the walk's
    half = 0.5 * (prof["upper"] - prof["lower"])
    assert abs(entry["lower"] - prof["lower"]) < 0.15 * half
    assert abs(entry["upper"] - prof["upper"]) < 0.15 * half
    # a measured contact (a Gaussian prior on the shift) leaves the Jacobian's error
    r2 = stage23.fit_stage23(d, f, toy_fixed_onset, **{**kw, "contact": {"sigma": 5e-9}})
    assert "t_c" not in r2.models["gel"]["profiles"]
