"""Acceptance of `afmcell batch` / `afmcell report` with the real reader and fit pipeline.

Curves: the bundled sample_curves/ (synthetic, with truth sidecars) when present, else the
same generator (afmcell.fitting.synth) writes them into a temporary folder.
"""

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from afmcell.batch.runner import BatchConfig, run_batch
from afmcell.fitting.pipeline import fit_file
from afmcell.fitting.settings import FitSettings

from conftest import SAMPLE_CURVES

CONDITIONS = ("milliq", "cacl2")
OUTPUTS = ("results.csv", "failures.csv", "summary.csv", "population_curves.csv")
#: sample curves per condition in the experiment folder (each is a full fit, ~2 s of CPU)
N_PER_CONDITION = 4


def make_folder(dest, n):
    """``dest/<condition>/`` with ``n`` sample curves each (and their sidecars)."""
    for cond in CONDITIONS:
        (dest / cond).mkdir(parents=True, exist_ok=True)
        have = sorted((SAMPLE_CURVES / cond).glob("*.csv")) if (SAMPLE_CURVES / cond).is_dir() \
            else []
        if len(have) >= n:
            for p in have[:n]:
                shutil.copy(p, dest / cond / p.name)
                side = p.with_name(p.stem + ".truth.json")
                if side.exists():
                    shutil.copy(side, dest / cond / side.name)
        else:
            from afmcell.fitting.synth import generate
            generate(dest, n=n, seed=0, conditions=(cond,))
    return dest


def add_bad_files(root):
    """One unreadable file, one without its spring constant, one without contact."""
    raw = next(p for p in sorted((root / "milliq").glob("*.csv"))
               if "deflection [V]" in p.read_text()[:2000])
    lines = raw.read_text().splitlines()
    (root / "cacl2" / "zz_nometa.csv").write_text(
        "\n".join(ln for ln in lines if "spring_constant" not in ln) + "\n")
    bad = list(lines)
    k = next(i for i, ln in enumerate(bad) if not ln.startswith("#")) + 5
    bad[k] = bad[k].split(",")[0] + ",abc" + "".join("," + c for c in bad[k].split(",")[2:])
    (root / "milliq" / "zz_unreadable.csv").write_text("\n".join(bad) + "\n")
    rng = np.random.default_rng(3)
    x, f = np.linspace(1500, -100, 800), rng.normal(0, 0.01, 800)
    (root / "cacl2" / "zz_nocontact.csv").write_text(
        "# tip_radius: 20 nm\nseparation [nm],force [nN]\n" +
        "\n".join(f"{a:.4f},{b:.6f}" for a, b in zip(x, f)) + "\n")


@pytest.fixture(scope="module")
def experiment(tmp_path_factory):
    root = make_folder(tmp_path_factory.mktemp("exp") / "exp", N_PER_CONDITION)
    add_bad_files(root)
    out = root.parent / "out"
    summary = run_batch(BatchConfig(root, out, jobs=2, progress=False))
    return root, out, summary


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_complete_outputs_with_exactly_three_failures(experiment):
    root, out, s = experiment
    assert s.n_results == 2 * N_PER_CONDITION and s.n_failures == 3
    for name in OUTPUTS + ("results.jsonl", "batch.json"):
        assert (out / name).stat().st_size > 0
    fails = {f["file"]: f for f in _rows(out / "failures.csv")}
    assert set(fails) == {"milliq/zz_unreadable.csv", "cacl2/zz_nometa.csv",
                          "cacl2/zz_nocontact.csv"}
    assert fails["milliq/zz_unreadable.csv"]["error"] == "InputError"
    assert "not a number" in fails["milliq/zz_unreadable.csv"]["reason"]
    assert fails["cacl2/zz_nometa.csv"]["error"] == "MetadataError"
    assert "--spring-constant" in fails["cacl2/zz_nometa.csv"]["reason"]
    assert fails["cacl2/zz_nocontact.csv"]["error"] == "NoContactError"
    rows = _rows(out / "results.csv")
    assert {r["condition"] for r in rows} == set(CONDITIONS)
    hdr = list(rows[0])
    for col in ("sigma_c [C/m^2]", "sigma_c_stderr [C/m^2]", "sigma_c_status",
                "contact_point [m]", "lambda_D [m]", "stage_I_present", "stage_II_start [m]"):
        assert col in hdr, col
    assert {r["sigma_c_status"] for r in rows if r["condition"] == "milliq"} == {"fitted"}
    assert {r["sigma_c_status"] for r in rows if r["condition"] == "cacl2"} == \
        {"not_determinable"}


def test_batch_values_are_the_pipelines(experiment):
    """Every row equals a direct fit_file() of that file: the batch adds nothing, loses nothing."""
    root, out, _ = experiment
    rows = {r["file"]: r for r in _rows(out / "results.csv")}
    for rel in sorted(rows)[::3]:
        res = next(fit_file(root / rel, FitSettings()))
        for name, p in res.parameters.items():
            got = rows[rel][f"{name}_status"]
            assert got == p.status
            if p.value is not None:
                assert float(rows[rel][f"{name} [{p.unit}]"]) == pytest.approx(p.value,
                                                                               rel=1e-12)


def test_summary_against_results(experiment):
    root, out, _ = experiment
    rows = _rows(out / "results.csv")
    summ = {(r["condition"], r["parameter"]): r for r in _rows(out / "summary.csv")}
    sig = np.array([float(r["sigma_c [C/m^2]"]) for r in rows if r["condition"] == "milliq"])
    row = summ[("milliq", "sigma_c")]
    assert int(row["n"]) == N_PER_CONDITION
    assert float(row["mean"]) == pytest.approx(sig.mean(), rel=1e-12)
    assert float(row["median"]) == pytest.approx(np.median(sig), rel=1e-12)
    assert float(row["sd"]) == pytest.approx(sig.std(ddof=1), rel=1e-9)
    assert int(summ[("cacl2", "sigma_c")]["n_not_determinable"]) == N_PER_CONDITION
    # the Milli-Q population curve shows the long-range repulsion before contact (x > 0)
    pop = [r for r in _rows(out / "population_curves.csv") if r["condition"] == "milliq"]
    x = np.array([float(r["separation [m]"]) for r in pop])
    f = np.array([float(r["force_mean [N]"]) for r in pop])
    near = (x > 5e-9) & (x < 50e-9)
    assert near.any() and np.all(f[near] > 0)


def test_dask_path_identical(experiment, tmp_path):
    distributed = pytest.importorskip("distributed")
    root, out, _ = experiment
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        run_batch(BatchConfig(root, tmp_path / "dask", scheduler=cluster.scheduler_address,
                              progress=False))
    for name in OUTPUTS:
        assert (tmp_path / "dask" / name).read_bytes() == (out / name).read_bytes(), name


def test_pdf_report_holds_the_summary(experiment, tmp_path):
    pypdf = pytest.importorskip("pypdf")
    from afmcell.report.data import load_results
    from afmcell.report.display import display_unit, fmt_num
    from afmcell.report.pdf import write_report
    root, out, _ = experiment
    data = load_results([out])
    titles = write_report(data, tmp_path / "r.pdf", per_curve="none")
    assert titles[:2] == ["summary", "comparison"] and titles[-1] == "methods"
    assert not any(t.startswith("curve ") for t in titles)
    pages = [p.extract_text() for p in pypdf.PdfReader(tmp_path / "r.pdf").pages]
    assert len(pages) == len(titles)
    summ = {(r["condition"], r["parameter"]): r for r in _rows(out / "summary.csv")}
    med = float(summ[("milliq", "sigma_c")]["median"])
    scale, label = display_unit("C/m^2", med)
    assert f"{fmt_num(med / scale)} {label}" in pages[0]
    assert f"Curves fitted: {2 * N_PER_CONDITION}" in pages[0] and "failures: 3" in pages[0]
    assert "zz_nocontact.csv" in pages[titles.index("failures")]
    assert "Eq" in pages[-1] or "eq" in pages[-1]          # models with their equations
    # the population curve follows the parameter histograms (6 panels a page: with t_c, N,
    # p, E_e it moves to a continuation page)
    assert any("force [nN]" in pg for t, pg in zip(titles, pages)
               if t.startswith("condition milliq"))
    # a per-curve page of a real result: curve with fits and stages, residuals, the table
    from afmcell.report.pages import curve_page
    rec = next(r for r in data.records() if r["condition"] == "milliq")
    fig = curve_page(rec)
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels == ["force [nN]", "residual [nN]"]
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "Stage I" in legend and any("Stage I" in t and "fit" in t for t in legend)
    texts = " ".join(t.get_text() for t in fig.texts)
    assert "sigma_c" in texts and "±" in texts


def _cmd(root, out, *extra):
    return [sys.executable, "-m", "afmcell", "batch", str(root), "-o", str(out), "-j", "1",
            "-q", *extra]


def test_killed_batch_resumed_equals_uninterrupted(experiment):
    """The experiment's folder (sample curves and the three bad files) through the CLI, killed
    after a few records and resumed, gives the outputs of the experiment's uninterrupted batch
    byte for byte (that batch ran in-process with two workers, this one with -j 1)."""
    root, ref, _ = experiment
    tmp = root.parent
    env = {**os.environ, "PYTHONPATH": os.getcwd()}
    n_all = 2 * N_PER_CONDITION + 3
    out = tmp / "killed"
    proc = subprocess.Popen(_cmd(root, out), env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    stores = (out / "results.jsonl", out / "failures.jsonl")

    def n_lines():
        return sum(p.read_bytes().count(b"\n") for p in stores if p.exists())
    t0 = time.time()
    while time.time() - t0 < 60 and proc.poll() is None:
        if n_lines() >= 3:
            break
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    n_done = n_lines()
    assert 3 <= n_done < n_all, f"kill came too late ({n_done} of {n_all} curves done)"
    assert not (out / "results.csv").exists()
    res = subprocess.run(_cmd(root, out, "--json"), env=env, capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["n_skipped"] == n_done and doc["n_run"] == n_all - n_done
    for name in OUTPUTS:
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name
    keys = [(r["file"], r["index"]) for r in _rows(out / "results.csv")]
    assert len(keys) == len(set(keys)) == 2 * N_PER_CONDITION
