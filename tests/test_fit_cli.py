"""`afmcell fit`: outputs, --json, and bad input (one-line error, non-zero exit, no traceback)."""
import json
import subprocess
import sys

import numpy as np
import pytest

from afmcell.cli import cli
from afmcell.cli._common import run_guarded

from conftest import ROOT, SAMPLE_CURVES

MQ = SAMPLE_CURVES / "milliq" / "milliq_000.csv"     # raw kind
CA = SAMPLE_CURVES / "cacl2" / "cacl2_001.csv"       # table kind


def run(capsys, *argv):
    code = run_guarded(cli, list(map(str, argv)))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_fit_writes_json_and_png(tmp_path, capsys):
    code, out, err = run(capsys, "fit", MQ, "-o", tmp_path)
    assert code == 0, err
    assert "sigma_c" in out and "C/m^2" in out and "nm" in out
    assert "HALF-angle" in out
    d = json.loads((tmp_path / "milliq_000.json").read_text())
    assert d["schema"] == "afmcell.fit" and d["parameters"]["sigma_c"]["status"] == "fitted"
    png = (tmp_path / "milliq_000.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_fit_json_stdout_only(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "fit", "--json", "--no-plot", MQ)
    assert code == 0, err
    d = json.loads(out)                       # stdout is exactly one JSON document
    assert d["input"]["path"].endswith("milliq_000.csv")
    assert list(tmp_path.iterdir()) == []     # --json without -o writes no files
    code, out, err = run(capsys, "fit", "--json", "--no-plot", MQ, CA)
    docs = json.loads(out)
    assert isinstance(docs, list) and len(docs) == 2
    assert docs[1]["parameters"]["sigma_c"]["status"] == "not_determinable"


def test_fit_options(tmp_path, capsys):
    code, out, err = run(capsys, "fit", "--json", "--no-plot", MQ, "--model", "superposition",
                         "--lambda-free", "--debye-length", "90nm", "--contact-model", "none")
    assert code == 0, err
    d = json.loads(out)
    assert d["settings"]["model"] == "superposition" and d["settings"]["lambda_free"]
    assert d["parameters"]["lambda_D"]["status"] == "fitted"
    assert d["parameters"]["E_hertz"]["status"] == "not_determinable"
    code, out, err = run(capsys, "fit", "--json", "--no-plot", MQ, "--tip-charge",
                         "-0.016C/m^2", "--eps-r", "78.5")
    d2 = json.loads(out)
    assert d2["models"]["stage1"]["fixed"]["sigma_t"] == -0.016
    code, out, err = run(capsys, "fit", "--json", "--no-plot", MQ)
    d1 = json.loads(out)
    # half the tip charge: twice the effective capsule charge (Eq. (20) ~ sigma_c sigma_t)
    assert d2["parameters"]["sigma_c"]["value"] == pytest.approx(
        2 * d1["parameters"]["sigma_c"]["value"], rel=1e-6)
    code, out, err = run(capsys, "fit", "--json", "--no-plot", MQ, "--medium", "cacl2")
    d = json.loads(out)
    assert d["parameters"]["lambda_D"]["value"] == pytest.approx(0.555e-9, rel=0.01)
    assert d["parameters"]["sigma_c"]["status"] == "not_determinable"
    code, out, err = run(capsys, "fit", "--json", "--no-plot", MQ, "--ionic-strength", "9.24uM",
                         "--half-angle", "15deg", "--tip-radius", "20nm")
    d = json.loads(out)
    assert d["parameters"]["lambda_D"]["value"] == pytest.approx(100e-9, rel=0.01)
    s = tmp_path / "s.json"
    s.write_text(json.dumps({"model": "blunted-cone", "debye_length": "100nm"}))
    code, out, err = run(capsys, "fit", "--json", "--no-plot", MQ, "--settings", s)
    assert code == 0, err
    assert json.loads(out)["models"]["stage1"]["model"] == "blunted-cone"


def test_several_curves_one_row_each(tmp_path, capsys):
    code, out, err = run(capsys, "fit", "--no-plot", "-o", tmp_path, MQ, CA)
    assert code == 0, err
    rows = [l for l in out.splitlines() if l.startswith(("milliq_000", "cacl2_001"))]
    assert len(rows) == 2


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def _good_rows(n=200):
    x = np.linspace(1000, -300, n)
    f = np.where(x < 0, -x * 0.01, 0.0)
    return "\n".join(f"{a:.4f},{b:.6f}" for a, b in zip(x, f))


BAD = {
    "empty": ("empty.csv", ""),
    "truncated": ("trunc.csv", "separation [nm],force [nN]\n" + _good_rows(50) + "\n12.5\n"),
    "non-numeric": ("nonnum.csv", "separation [nm],force [nN]\n" + _good_rows(50)
                    + "\nabc,def\n"),
    "wrong-unit": ("unit.csv", "separation [kg],force [nN]\n" + _good_rows(50) + "\n"),
    "nan": ("nan.csv", "separation [nm],force [nN]\n" + _good_rows(50) + "\n5.0,nan\n"),
    "single-segment": ("retract.csv", "tip position [nm],force [nN],segment\n"
                       + "\n".join(f"{1000 - i},{0.0},1" for i in range(100)) + "\n"),
    "missing-metadata": ("raw.csv", "height [nm],deflection [V]\n"
                         + "\n".join(f"{1000 - i},{0.001 * i}" for i in range(100)) + "\n"),
    "no-contact": ("flat.csv", "separation [nm],force [nN]\n" + "\n".join(
        f"{1000 - 2 * i},{v:.6f}" for i, v in
        enumerate(np.random.default_rng(0).normal(0, 0.01, 600))) + "\n"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_one_line_error(tmp_path, capsys, case):
    name, text = BAD[case]
    p = _write(tmp_path, name, text)
    code, out, err = run(capsys, "fit", "--no-plot", "-o", tmp_path, p)
    assert code != 0
    lines = [l for l in err.splitlines() if l.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err and "internal error" not in err
    assert out == ""
    if case == "single-segment":
        assert "no approach segment" in err
    if case == "missing-metadata":
        assert "--spring-constant" in err or "--sensitivity" in err


def test_bad_input_subprocess(tmp_path):
    """Through the real entry point: a file that does not exist and a no-contact curve."""
    p = _write(tmp_path, *BAD["no-contact"])
    for arg in (p, tmp_path / "missing.csv"):
        r = subprocess.run([sys.executable, "-m", "afmcell", "fit", "--no-plot", str(arg)],
                           capture_output=True, text=True, cwd=tmp_path)
        assert r.returncode != 0
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_bad_option_values(capsys):
    for argv in (["--debye-length", "100"], ["--half-angle", "-3deg"],
                 ["--ionic-strength", "5nm"], ["--model", "nope"]):
        code, out, err = run(capsys, "fit", "--no-plot", MQ, *argv)
        assert code == 2, (argv, err)
        assert "Traceback" not in err


def test_generate_command(tmp_path, capsys):
    code, out, err = run(capsys, "generate", tmp_path, "-n", "1", "--condition", "cacl2",
                         "--points", "300")
    assert code == 0, err
    files = sorted((tmp_path / "cacl2").iterdir())
    assert [f.name for f in files] == ["cacl2_000.csv", "cacl2_000.truth.json"]


def test_docs_json_example_matches_the_contract():
    text = (ROOT / "docs" / "json.md").read_text()
    block = text.split("```json\n", 1)[1].split("```", 1)[0]
    doc = json.loads(block)
    from afmcell.fitting.pipeline import fit_file
    live = next(fit_file(MQ)).to_dict()
    assert set(doc) == set(live)
    assert set(doc["input"]) == set(live["input"])
    # the raw sample file's deflection column is in V (typed metadata, not extra)
    assert live["input"]["deflection_signal_unit"] == doc["input"]["deflection_signal_unit"] == "V"
    assert set(doc["parameters"]) == set(live["parameters"])
    for name, p in live["parameters"].items():
        assert set(p) == set(doc["parameters"][name])
    assert [s["name"] for s in doc["stages"]] == ["I", "II", "III"]
