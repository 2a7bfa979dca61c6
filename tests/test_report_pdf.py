"""The PDF report: pages present, text holds the summary values, nothing empty."""

import csv
import json

import numpy as np
import pytest

from afmcell.batch.runner import BatchConfig, run_batch
from afmcell.report.data import load_results
from afmcell.report.display import display_unit, fmt_num, fmt_pm
from afmcell.report.pdf import render_page_png, resolve_mode, write_report

from test_batch_machinery import FAKE, _folder

pypdf = pytest.importorskip("pypdf")


@pytest.fixture(scope="module")
def batch_out(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rep")
    root, _ = _folder(tmp, n=4)
    run_batch(BatchConfig(root, tmp / "out", jobs=1, backend=FAKE, progress=False))
    return tmp / "out"


def _text(path):
    r = pypdf.PdfReader(path)
    return [p.extract_text() for p in r.pages]


def test_report_pages_and_summary_values(batch_out, tmp_path):
    data = load_results([batch_out])
    titles = write_report(data, tmp_path / "r.pdf", per_curve="all")
    assert titles[0] == "summary" and titles[-1] == "methods"
    assert {"condition milliq", "condition cacl2", "comparison", "failures"} <= set(titles)
    assert sum(t.startswith("curve ") for t in titles) == 8
    pages = _text(tmp_path / "r.pdf")
    assert len(pages) == len(titles)
    first = pages[0]
    assert "Curves fitted: 8" in first and "failures: 3" in first
    summ = {(r["condition"], r["parameter"]): r for r in csv.DictReader(open(batch_out /
                                                                           "summary.csv"))}
    for cond in ("milliq", "cacl2"):     # the summary CSV's medians, in display units
        med = float(summ[(cond, "k_eff")]["median"])
        scale, label = display_unit("N/m", med)
        assert label == "mN/m"
        assert f"{fmt_num(med / scale)} mN/m" in first
        assert "not determinable ×4" in first
    fail_text = pages[titles.index("failures")]
    for f in ("unreadable.csv", "nometa.csv", "nocontact.csv", "NoContactError",
              "MetadataError"):
        assert f in fail_text
    # a curve page carries that curve's fitted values with ±
    rec = next(json.loads(x) for x in open(batch_out / "results.jsonl"))
    k = rec["result"]["parameters"]["k_eff"]
    page = pages[titles.index(f"curve {rec['file']}#{rec['index']}")]
    assert fmt_pm(k["value"], k["stderr"], "N/m") in page
    assert "tip–sample separation [nm]" in page or "separation [nm]" in page
    assert "force [nN]" in page
    assert "afmcell" in pages[-1] and "linear" in pages[-1]


def test_per_curve_modes_and_auto(batch_out, tmp_path):
    data = load_results([batch_out])
    assert resolve_mode("auto", 10) == "all" and resolve_mode("auto", 500) == "failed"
    from afmcell.report.pdf import _figures
    t_none = [t for t, _ in _figures(data, "none")]
    assert not any(t.startswith("curve ") for t in t_none) and t_none[-1] == "methods"
    t_failed = [t for t, _ in _figures(data, "failed")]
    assert not any(t.startswith("curve ") for t in t_failed)   # no fitted param failed
    assert sum(t.startswith("curve ") for t, _ in _figures(data, "auto")) == 8


def test_no_empty_panels_for_absent_parameters(batch_out):
    data = load_results([batch_out])
    from afmcell.report import pages
    figs = pages.condition_pages(data, "milliq")
    # sigma_c is never fitted (not determinable): only k_eff, contact_point + population curve
    assert len(figs) == 1 and len(figs[0].axes) == 3
    titles = [ax.get_title() for ax in figs[0].axes]
    assert not any("sigma_c" in t for t in titles)
    for ax in figs[0].axes:
        assert "[" in ax.get_xlabel() and ax.get_ylabel()


def test_report_from_fit_json_files(batch_out, tmp_path):
    """Loose JSON results (as `afmcell fit` writes them): condition = parent folder."""
    for i, line in enumerate(open(batch_out / "results.jsonl")):
        rec = json.loads(line)
        d = tmp_path / rec["condition"]
        d.mkdir(exist_ok=True)
        (d / f"r{i}.json").write_text(json.dumps(rec["result"]))
    files = sorted(str(p) for p in tmp_path.glob("*/*.json"))
    data = load_results(files)
    assert data.n_results == 8 and data.conditions == ["cacl2", "milliq"]
    ref = load_results([batch_out])
    for a, b in zip(sorted(data.summary, key=lambda s: (s["condition"], s["parameter"])),
                    sorted(ref.summary, key=lambda s: (s["condition"], s["parameter"]))):
        assert a["parameter"] == b["parameter"] and a["n"] == b["n"]
        if a["n"]:
            assert a["median"] == pytest.approx(b["median"], rel=1e-12)
    titles = write_report(data, tmp_path / "j.pdf", per_curve="none")
    assert "failures" not in titles and len(_text(tmp_path / "j.pdf")) == len(titles)


def test_render_png(batch_out, tmp_path):
    p = render_page_png(load_results([batch_out]), tmp_path / "s.png", page="condition")
    assert p.stat().st_size > 10_000


def test_display_units():
    assert display_unit("m", 320e-9) == (1e-9, "nm")
    assert display_unit("Pa", 2.3e5) == (1e3, "kPa")
    assert display_unit("N", 3e-9) == (1e-9, "nN")
    assert fmt_pm(-2.0e-4, 1e-5, "C/m^2") == "-200 ± 10 µC/m²"
    assert np.isclose(display_unit("rad", 0.26)[0], np.pi / 180)


def test_cli_report_and_batch_report(batch_out, tmp_path):
    import subprocess
    import sys
    r = subprocess.run([sys.executable, "-m", "afmcell", "report", str(batch_out), "-o",
                        str(tmp_path / "c.pdf"), "--per-curve", "none", "--json"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["pages"][0] == "summary" and doc["n_failures"] == 3
    bad = subprocess.run([sys.executable, "-m", "afmcell", "report", str(tmp_path / "c.pdf")],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 1 and "Traceback" not in bad.stderr and "error" in bad.stderr


def test_auto_mode_caps_flagged_pages(batch_out, monkeypatch):
    from afmcell.report import pdf
    from afmcell.report.pages import wants_curve_page
    data = load_results([batch_out])
    monkeypatch.setattr(pdf, "AUTO_ALL", 2)           # "large" batch
    monkeypatch.setattr(pdf, "AUTO_MAX_PAGES", 3)
    monkeypatch.setattr(pdf.pages, "wants_curve_page", lambda rec, mode: True)
    titles = [t for t, _ in pdf._figures(data, "auto")]
    assert sum(t.startswith("curve ") for t in titles) == 3
    assert wants_curve_page({"result": {"parameters": {"a": {"status": "failed"}}}}, "failed")


@pytest.mark.parametrize("values", [[2.4e24], [2.4e24, 2.4e24], [0.0], [3.1e-7, 3.3e-7, 2.9e-7]])
def test_histogram_of_one_value_or_equal_values(values):
    """A report of one curve: one value of N (2.4e24 m^-3) made numpy's default range, v +- 0.5,
    vanish in float ("Too many bins for data range"); the panel is drawn around the value."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from afmcell.report.figures import histogram_panel
    fig, ax = plt.subplots()
    histogram_panel(ax, np.asarray(values, dtype=float), "N", "m^-3")
    counts = [p.get_height() for p in ax.patches if hasattr(p, "get_height")]
    assert sum(counts) == len(values)
    plt.close(fig)
