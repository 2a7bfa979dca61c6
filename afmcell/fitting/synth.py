"""Seeded synthetic force curves for the paper's two conditions, each with a truth sidecar.

Physics: :class:`afmcell.physics.forward.ForwardCurve` (Stage I: Eq. (20); Stages II/III: the
pluggable contact model, by default the Winkler gel capsule in series with the envelope).
Instrument: the piezo moves at constant speed (uniform steps in *height*); the tip position is
``height + deflection``; noise is white Gaussian on the deflection (5–20 pN in force); the
baseline has an offset and a tilt linear in height; spring constant and sensitivity vary per
curve. Three file kinds rotate: ``raw`` (height [nm], deflection [V], spring constant and
sensitivity in the header), ``table`` (height, tip position, force, segment) and ``sepforce``
(a two-column ``separation [nm],force [nN]`` table with approach then retract and no segment
column; its separation is the true separation plus a random offset, recorded in the sidecar).

The sidecar ``<name>.truth.json`` records every true parameter (SI, with units), the noise,
the baseline, the file kind, the seed and the true stage boundaries in **separation from the
true contact** (metres), plus ``contact_tip_position``: where that contact is in the file's
tip-position coordinate (so boundaries compare in any coordinate). Stage definitions follow
:mod:`afmcell.preprocess.segment` (Stage I start: double-layer force = 2 x noise; II -> III:
capsule stiffness = envelope stiffness).

Reproducible: curve ``i`` of a condition uses ``default_rng([seed, condition_index, i])``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Callable

import numpy as np

from .. import __version__
from ..errors import ParameterError
from ..io.curve import Curve, CurveMetadata, file_sha256
from ..io.writers import write_curve_csv
from ..params import MEDIA
from ..physics.forward import ForwardCurve, SeriesCapsuleEnvelope, indentation_for_force

# The paper's two conditions (theory.md §5). lambda0 and E_c (at eps_c = 0.4) are the gel
# model's reference values of theory.md §7 (reproduced by afmcell.physics.gel): 0.055 mM for
# Milli-Q (v_w c0 = 1e-6), 100 mM for CaCl2 (the bath's v_w c0 = 2e-3 is 111 mM; E_c is flat
# there, theory.md §2.3). Fixed numbers, so that the sample curves never depend on solver details.
CONDITIONS = {
    "milliq": dict(index=0, medium="milliq", t_c=320e-9, lambda_D=MEDIA["milliq"].debye_length,
                   sigma_c=-2e-4, k_e=0.074, lambda0=13.734, E_c=230.9,
                   E_c_source="theory.md §7: gel model E_c at c0 = 0.055 mM, eps_c = 0.4"),
    "cacl2": dict(index=1, medium="cacl2", t_c=152e-9, lambda_D=MEDIA["cacl2"].debye_length,
                  sigma_c=-2e-4, k_e=0.082, lambda0=8.300, E_c=387.1,
                  E_c_source="theory.md §7: gel model E_c at c0 = 100 mM, eps_c = 0.4"),
}
KINDS = ("raw", "table", "sepforce")
STAND_IN_NOTE = ("Stages II/III: analytic stand-in, not the FE model (Winkler gel bed under a "
                 "capped-cone tip with a stand-in strain-stiffening law sigma = E_c eps/(1 - "
                 "eps/eps_max)^3 whose E_c is the gel model's compressive modulus at eps_c = "
                 "0.4, envelope spring in series)")


def default_contact(cond: dict, rng, R_t: float, half_angle: float) -> SeriesCapsuleEnvelope:
    """The default Stage II/III model with per-curve scatter (t_c 5 %, k_e 5 %)."""
    return SeriesCapsuleEnvelope(t_c=cond["t_c"] * rng.normal(1.0, 0.05),
                                 E_c=cond["E_c"], lambda0=cond["lambda0"],
                                 k_e=cond["k_e"] * rng.normal(1.0, 0.05), R_t=R_t,
                                 half_angle=half_angle, E_c_source=cond["E_c_source"])


def synth_curve(condition: str, index: int, *, seed: int = 0, n_approach: int = 1000,
                n_retract: int = 300, kind: str | None = None,
                contact_factory: Callable | None = None) -> tuple[Curve, dict, dict]:
    """One synthetic curve: ``(curve, truth, extras)``; ``extras`` has the file kind etc."""
    if condition not in CONDITIONS:
        raise ParameterError(f"unknown condition {condition!r}; known: {', '.join(CONDITIONS)}")
    cond = CONDITIONS[condition]
    rng = np.random.default_rng([seed, cond["index"], index])
    kind = kind or KINDS[index % len(KINDS)]
    R_t, half_angle = 20e-9, math.radians(15.0)
    contact = (contact_factory or default_contact)(cond, rng, R_t, half_angle)
    fwd = ForwardCurve(sigma_c=cond["sigma_c"] * rng.normal(1.0, 0.05),
                       lambda_D=cond["lambda_D"], R_t=R_t, half_angle=half_angle,
                       contact=contact)
    noise = float(rng.uniform(5e-12, 20e-12))
    k = float(rng.uniform(0.04, 0.08))
    sens = float(rng.uniform(40e-9, 80e-9))
    f_max = float(rng.uniform(3.5e-9, 4.5e-9))
    f_max = min(f_max, float(getattr(contact, "max_force", math.inf)))   # an FE run's end
    x_far = float(rng.uniform(1.2e-6, 1.5e-6))
    cell_R = float(rng.normal(352e-9, 31e-9))
    cell_R = float(getattr(contact, "cell_radius", cell_R))   # an FE cell has its own R
    uses_R = hasattr(contact, "cell_radius")
    x_min = indentation_for_force(fwd, f_max)
    # fine separation grid -> height = tip - F/k is monotone in x; sample uniform heights
    xs = np.linspace(x_far, x_min, 20000)
    Fs = fwd.force(xs)
    contact_tip = float(rng.uniform(1.0e-6, 3.0e-6))          # tip position at true contact
    hs = xs + contact_tip - Fs / k
    h_app = np.linspace(hs[0], hs[-1], n_approach)
    x_app = np.interp(-h_app, -hs, xs)
    h_ret = np.linspace(hs[-1], hs[0], n_retract)
    x_ret = np.interp(-h_ret, -hs, xs)
    height = np.concatenate([h_app, h_ret])
    x_true = np.concatenate([x_app, x_ret])
    offset = float(rng.normal(0.0, 30e-12))
    tilt = float(rng.normal(0.0, 30e-12 / 1e-6))             # N per m of height
    F_meas = (fwd.force(x_true) + offset + tilt * (height - height[0])
              + rng.normal(0.0, noise, height.size))
    defl = F_meas / k
    seg = np.concatenate([np.zeros(n_approach, np.int8), np.ones(n_retract, np.int8)])
    rate = 2000.0
    md = CurveMetadata(spring_constant=k, sensitivity=sens, tip_radius=R_t,
                       half_angle=half_angle, medium=cond["medium"])
    curve = Curve(height=height, force=F_meas, segment=seg, metadata=md, deflection=defl,
                  time=np.arange(height.size) / rate, tip_position=height + defl)
    bounds = fwd.stage_boundaries(noise, x_min)
    truth = {
        "synthetic": True, "generator": "afmcell.fitting.synth", "afmcell": __version__,
        "seed": seed, "condition": condition, "index": index, "kind": kind,
        "parameters": {
            "sigma_c": {"value": fwd.sigma_c, "unit": "C/m^2"},
            "lambda_D": {"value": fwd.lambda_D, "unit": "m"},
            "sigma_t": {"value": fwd.sigma_t, "unit": "C/m^2"},
            "R_t": {"value": R_t, "unit": "m"},
            "half_angle": {"value": half_angle, "unit": "rad", "note": "half-angle of the cone"},
            "eps_r": {"value": fwd.eps_r, "unit": ""},
            "R": {"value": cell_R, "unit": "m",
                  "note": "cell radius (the FE cell's)" if uses_R else "cell radius (recorded "
                  "only; the analytic stand-in does not use it)"},
            "spring_constant": {"value": k, "unit": "N/m"},
            "sensitivity": {"value": sens, "unit": "m/V"},
            "noise_rms": {"value": noise, "unit": "N"},
            "baseline_offset": {"value": offset, "unit": "N"},
            "baseline_tilt": {"value": tilt, "unit": "N/m", "note": "force per metre of height"},
            "max_force": {"value": f_max, "unit": "N"},
        },
        "contact_model": contact.describe(),
        "double_layer_model": fwd.dl_model,
        "stand_in": getattr(contact, "stand_in_note", STAND_IN_NOTE),
        "contact_tip_position": {"value": contact_tip, "unit": "m",
                                 "note": "tip position (height + deflection) at true contact"},
        "stages": [dict(name=n, unit="m", **bounds[n]) for n in ("I", "II", "III")],
        "stage_definitions": {"I_start": "double-layer force = 2 x noise_rms (present if its "
                              "value at contact >= 3 x noise_rms)", "I_II": "contact, "
                              "separation 0", "II_III": "capsule stiffness = envelope stiffness"},
    }
    extras = {"x_true": x_true, "x_min": x_min, "forward": fwd}
    return curve, truth, extras


def write_synth(curve: Curve, truth: dict, path: Path, rng=None) -> Path:
    """Write the curve in its kind's format and the sidecar next to it."""
    path = Path(path)
    kind = truth["kind"]
    note = (f"SYNTHETIC curve generated by afmcell {__version__} (afmcell generate, seed "
            f"{truth['seed']}, condition {truth['condition']}, index {truth['index']}); "
            f"truth in {path.stem}.truth.json")
    if kind == "raw":
        write_curve_csv(path, curve, raw=True, note=note)
    elif kind == "table":
        md = curve.metadata
        from dataclasses import replace
        c2 = replace(curve, metadata=replace(md, sensitivity=None), time=None)
        write_curve_csv(path, c2, raw=False, note=note)
    elif kind == "sepforce":
        rng = rng or np.random.default_rng([truth["seed"], truth["index"], 99])
        shift = float(rng.uniform(-50e-9, 50e-9))
        contact_tip = truth["contact_tip_position"]["value"]
        sep = curve.tip_position - contact_tip + shift
        md = curve.metadata
        lines = ["# " + note.replace(":", " -"),
                 f"# tip_radius: {md.tip_radius * 1e9:.6g} nm",
                 f"# half_angle: {math.degrees(md.half_angle):.6g} deg",
                 f"# medium: {md.medium}",
                 "separation [nm],force [nN]"]
        with open(path, "w", encoding="utf-8", newline="\n") as fh:
            fh.write("\n".join(lines) + "\n")
            np.savetxt(fh, np.column_stack([sep * 1e9, curve.force * 1e9]), fmt="%.7g",
                       delimiter=",")
        truth = dict(truth)
        truth["contact_tip_position"] = {
            "value": shift, "unit": "m",
            "note": "this file gives separation only: the file's separation at true contact"}
    else:
        raise ParameterError(f"unknown file kind {kind!r}")
    truth = dict(truth)
    truth["file"] = {"name": path.name, "sha256": file_sha256(path)}
    side = path.with_name(path.stem + ".truth.json")
    side.write_text(json.dumps(truth, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    return path


def generate(out_dir, *, n: int = 20, seed: int = 0, conditions=("milliq", "cacl2"),
             n_approach: int = 1000, n_retract: int = 300, kinds=None,
             contact_factory: Callable | None = None, progress=None) -> list[Path]:
    """Write ``n`` curves per condition to ``out_dir/<condition>/<condition>_NNN.csv``."""
    out = []
    for cname in conditions:
        folder = Path(out_dir) / cname
        folder.mkdir(parents=True, exist_ok=True)
        for i in range(n):
            kind = None if kinds is None else kinds[i % len(kinds)]
            curve, truth, _ = synth_curve(cname, i, seed=seed, n_approach=n_approach,
                                          n_retract=n_retract, kind=kind,
                                          contact_factory=contact_factory)
            p = write_synth(curve, truth, folder / f"{cname}_{i:03d}.csv")
            out.append(p)
            if progress:
                progress(p)
    return out


def load_truth(curve_path) -> dict:
    """The sidecar of a synthetic curve file."""
    p = Path(curve_path)
    return json.loads(p.with_name(p.stem + ".truth.json").read_text(encoding="utf-8"))
