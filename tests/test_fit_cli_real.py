"""Every real curve is fitted by the full pipeline, or refused with a one-line metadata error."""
import pytest

from afmcell.errors import AfmcellError, MetadataError
from afmcell.fitting.pipeline import fit_file
from afmcell.io.readers import find_curve_files

NEEDS = {"fmt-ntmdt-txt": {"spring_constant": 0.055, "sensitivity": "61nm/nA"},
         "fmt-afm-workshop": {"spring_constant": 0.05}}


def test_every_real_curve_fits_or_is_refused_clearly(real_curves, real_fits):
    files = find_curve_files(real_curves)
    assert len(files) >= 7
    fitted = 0
    for p in files:
        with pytest.raises(MetadataError) if any(p.name.startswith(k) for k in NEEDS) \
                else _nothing():
            results, err = real_fits(p.name)      # fit_file(p), once per session
            for r in results:
                fitted += 1
                assert {s.name for s in r.stages} == {"I", "II", "III"}
                assert r.parameters["sigma_c"].status in ("fitted", "not_determinable")
                assert r.to_json()
            if err is not None:
                raise err
        for key, ov in NEEDS.items():
            if p.name.startswith(key):
                try:
                    results = list(fit_file(p, **ov))
                except AfmcellError as err:       # refused, but with a clear one-line reason
                    assert "\n" not in str(err)
                else:
                    assert results
    assert fitted >= 10


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_map_file_one_json_per_pixel_and_one_row_each(real_curves, tmp_path, capsys):
    import json

    from afmcell.cli import cli
    from afmcell.cli._common import run_guarded
    m = real_curves / "fmt-jpk-fd_map2x2_extracted.jpk-force-map"
    code = run_guarded(cli, ["fit", "--no-plot", "-o", str(tmp_path), str(m)])
    out = capsys.readouterr().out
    assert code == 0
    names = sorted(p.name for p in tmp_path.glob("*.json"))
    assert names == [f"fmt-jpk-fd_map2x2_extracted_{i:04d}.json" for i in range(4)]
    assert sum(l.startswith("fmt-jpk-fd_map2x2") for l in out.splitlines()) == 4
    code = run_guarded(cli, ["fit", "--no-plot", "--json", str(m)])
    docs = json.loads(capsys.readouterr().out)
    assert [d["input"]["index"] for d in docs] == [0, 1, 2, 3]
