"""CurveMetadata.deflection_signal_unit: what the sensitivity converts (V, A for NT-MDT current
exports, m when no signal is known), set by every reader, kept by the writer's round trip."""
import numpy as np
import pytest

from afmcell.errors import ParameterError
from afmcell.io import readers, writers
from afmcell.io.curve import CurveMetadata

NTMDT = "fmt-ntmdt-txt-fd_2015_01_17_gel4-0,1_mQ_adh_6B_Curve_DFL_Height_51.txt"
K, S_A = 0.055, 61e-9 / 1e-9          # N/m; 61 nm/nA = 61 m/A


def _table(tmp_path, name, signal_col, signal, *, sens_line="# sensitivity: 61 nm/nA"):
    n = 40
    z = np.linspace(2000.0, 1000.0, n)                       # nm, approach
    rows = "\n".join(f"{a:.6f},{b:.9g},0" for a, b in zip(z, signal))
    p = tmp_path / name
    p.write_text(f"# spring_constant: {K} N/m\n{sens_line}\n"
                 f"height [nm],{signal_col},segment\n{rows}\n")
    return p


def _signal():
    return np.clip(np.linspace(-0.2, 1.5, 40), 0.0, None)   # a current ramp [nA]


def test_default_and_validation():
    md = CurveMetadata()
    assert md.deflection_signal_unit == "m" and md.sensitivity_unit == "m/V"
    assert CurveMetadata(deflection_signal_unit="A").sensitivity_unit == "m/A"
    assert md.to_dict()["deflection_signal_unit"] == "m"
    with pytest.raises(ParameterError, match="deflection_signal_unit"):
        CurveMetadata(deflection_signal_unit="nA")


def test_current_column_sets_A_and_scales_by_k_s(tmp_path):
    sig = _signal()
    (c,) = readers.read_curves(_table(tmp_path, "i.csv", "deflection [nA]", sig))
    md = c.metadata
    assert md.deflection_signal_unit == "A" and md.sensitivity == pytest.approx(S_A)
    assert "deflection_signal_unit" not in md.extra
    assert md.to_dict()["deflection_signal_unit"] == "A"
    assert np.allclose(c.force, K * S_A * sig * 1e-9, rtol=1e-8, atol=0)   # %.9g in the file


@pytest.mark.parametrize("col,sens,unit", [("deflection [V]", "60 nm/V", "V"),
                                           ("deflection [nm]", "60 nm/V", "V"),
                                           ("deflection [nm]", None, "m"),
                                           ("force [nN]", "61 nm/nA", "A"),
                                           ("force [nN]", "60 nm/V", "V"),
                                           ("force [nN]", None, "m")])
def test_each_reader_path_sets_the_unit(tmp_path, col, sens, unit):
    """A signal column's unit decides; without one, the unit the sensitivity line is per;
    with neither, no signal is known ('m')."""
    line = f"# sensitivity: {sens}" if sens else "# medium: milliq"
    (c,) = readers.read_curves(_table(tmp_path, "t.csv", col, _signal(), sens_line=line))
    assert c.metadata.deflection_signal_unit == unit


@pytest.mark.parametrize("raw", [True, False])
def test_writer_keeps_a_current_signal(tmp_path, raw):
    sig = _signal()
    (c,) = readers.read_curves(_table(tmp_path, "i.csv", "deflection [nA]", sig))
    out = writers.write_curve_csv(tmp_path / "w.csv", c, raw=raw)
    text = out.read_text()
    assert "sensitivity: 61 nm/nA" in text and "nm/V" not in text
    assert ("deflection [nA]" in text) == raw and "deflection [V]" not in text
    (back,) = readers.read_curves(out)
    assert back.metadata.deflection_signal_unit == "A"
    assert back.metadata.sensitivity == pytest.approx(S_A, rel=1e-12)
    assert np.allclose(back.force, c.force, rtol=1e-9, atol=1e-21)


def test_ntmdt_real_file_is_a_current_signal(real_curves, tmp_path):
    (c,) = readers.read_curves(real_curves / NTMDT, spring_constant="0.055N/m",
                               sensitivity="61nm/nA")
    md = c.metadata
    assert md.deflection_signal_unit == "A" and md.sensitivity_unit == "m/A"
    assert "deflection_signal_unit" not in md.extra
    # the raw export round-trips as a current: the same signal [nA] the file holds
    out = writers.write_curve_csv(tmp_path / "nt.csv", c, raw=True)
    (back,) = readers.read_curves(out)
    assert back.metadata.deflection_signal_unit == "A"
    assert np.allclose(back.force, c.force, rtol=1e-9, atol=1e-21)
    # ... and holds the file's own approach deflection column [nA]
    rows = [ln.split(",") for ln in out.read_text().splitlines() if not ln.startswith("#")][1:]
    approach = np.array([float(r[1]) for r in rows if r[2] == "0"])
    raw = np.loadtxt(real_curves / NTMDT, converters=lambda s: float(s.replace(",", ".")))
    assert approach.max() == pytest.approx(raw[:, 1].max(), rel=1e-9)
    assert approach.min() == pytest.approx(raw[:, 1].min(), rel=1e-9)


def test_other_real_formats(real_curves):
    (jpk,) = readers.read_curves(real_curves / "fmt-jpk-fd_spot3-0192.jpk-force")
    assert jpk.metadata.deflection_signal_unit == "V"       # vDeflection [V], s in m/V
    (ws,) = readers.read_curves(real_curves / "fmt-afm-workshop-fd_single_2020-02-14_13.41.25.csv",
                                spring_constant="40N/m")
    assert ws.metadata.deflection_signal_unit == "m"        # force given, no sensitivity
