"""Measured profiles: the readers against independent references, the registry's
provenance, and the ``roadbench profiles`` listing."""

import hashlib
from pathlib import Path

import numpy as np
import pytest

from roadbench.cli import main
from roadbench.condition.iri import iri
from roadbench.physics.measured import (
    DATA_DIR,
    MEASURED,
    lay_in_flat,
    measured_names,
    measured_profile,
    provenance,
    read_crg,
    read_profile,
    read_xz,
    road_for_drive,
)

HERE = Path(__file__).parent / "data"
BELGIAN = DATA_DIR / "opencrg_belgian_block.crg"

#: z (m) at (v, u) evaluated by OpenCRG's own C library (c-api/baselib of asam-ev/OpenCRG
#: at commit 6eeb2cd567903fe1e89fcf54cbcb8ff16e42f23f, crgLoaderReadFile + crgEvaluv2z,
#: compiled and run outside this repository) on the shipped belgian_block.crg; v = 0.333
#: lies between two long sections and u = 731.23 between two rows (bilinear in both).
OPENCRG_C = {
    0.0: {730.0: 2.13159323, 730.5: 2.07082677, 731.23: 2.12143397, 735.0: 2.07817674,
          739.99: 2.13829184, 740.0: 2.13811088},
    -0.75: {730.0: 2.12702656, 730.5: 2.05315614, 731.23: 2.10944176, 735.0: 2.08148742,
            739.99: 2.13567972, 740.0: 2.13585687},
    0.333: {730.0: 2.13313715, 730.5: 2.09745097, 731.23: 2.11928885, 735.0: 2.12009735,
            739.99: 2.14304562, 740.0: 2.14221575},
}


@pytest.mark.parametrize("v", sorted(OPENCRG_C))
def test_krbi_cut_matches_opencrgs_c_library(v):
    prof = read_crg(BELGIAN, lateral=v)
    assert prof.x[0] == pytest.approx(730.0) and prof.x[-1] == pytest.approx(740.0)
    assert prof.dx == pytest.approx(0.01) and prof.x.size == 1001
    for u, z in OPENCRG_C[v].items():
        assert prof.elevation(u) == pytest.approx(z, abs=2e-8)  # 9 digits printed


def test_lrfi_text_cut_is_the_files_column():
    """handmade_straight.crg: 7 long sections at v = -1.5..1.5 m by 0.5 m, 23 rows by 1 m,
    written as fixed-width text (negative numbers touching, '*missing*' placeholders).
    The column at v = 0 as printed in the file; v = 0.25 is the mean of v = 0 and 0.5
    (OpenCRG's C library gives 0.00555555 at u = 1 and 7 there too)."""
    f = HERE / "opencrg_handmade_straight.crg"
    col4 = [0, 1, 1, 1, 1, 1, 0, 0, 0, 1, 2, 2, 2, 1, 0, 0, 0, 1, 2, 3, 2, 1, 0]
    col5 = [0, 0, 1, 1, 1, 0, 0, 1, 0, 0, 1, 2, 1, 0, 0, -1, 0, 0, 1, 2, 1, 0, 0]
    centre = read_crg(f, lateral=0.0)
    np.testing.assert_allclose(centre.x, np.arange(23.0))
    np.testing.assert_allclose(centre.z, np.array(col4) * 0.0111111, atol=1e-9)
    quarter = read_crg(f, lateral=0.25)
    np.testing.assert_allclose(quarter.z, (np.array(col4) + col5) / 2 * 0.0111111, atol=1e-9)
    assert quarter.elevation(1.0) == pytest.approx(0.0055555501, abs=1e-9)
    # the rightmost section has '*missing*' in rows 8 and 9: undefined inside the cut
    with pytest.raises(ValueError, match="2 undefined sample"):
        read_crg(f, lateral=-1.5)
    with pytest.raises(ValueError, match="outside the surface"):
        read_crg(f, lateral=2.0)


def test_the_copy_with_converted_line_endings_is_refused(tmp_path):
    """The same file with its CR LF pairs turned into LF (as in crg-bin/ of the source
    commit): its binary data no longer fill whole 80-byte records."""
    bad = tmp_path / "bb.crg"
    bad.write_bytes(BELGIAN.read_bytes().replace(b"\r\n", b"\n"))
    with pytest.raises(ValueError, match="80-byte records"):
        read_crg(bad)


def test_xz_text_with_and_without_header(tmp_path):
    x = 0.25 * np.arange(100)
    z = 1e-3 * np.sin(x)
    (tmp_path / "a.txt").write_text("".join(f"{a:.4f} {b:.7f}\n" for a, b in zip(x, z,
                                                                               strict=True)))
    (tmp_path / "b.csv").write_text("z,x,lane\n" + "".join(
        f"{b:.7f},{a:.4f},1\n" for a, b in zip(x, z, strict=True)))
    for name in ("a.txt", "b.csv"):
        p = read_profile(tmp_path / name)
        np.testing.assert_allclose(p.x, x)
        np.testing.assert_allclose(p.z, z, atol=1e-7)
    (tmp_path / "c.txt").write_text("0 1\n1 2\n3 4\n")
    with pytest.raises(ValueError, match="uniformly spaced"):
        read_xz(tmp_path / "c.txt")
    (tmp_path / "d.txt").write_text("0 1\n1 x\n")
    with pytest.raises(ValueError, match="row 2"):
        read_xz(tmp_path / "d.txt")


@pytest.mark.parametrize("name", measured_names())
def test_every_shipped_profile_has_its_provenance_and_licence(name):
    prov = provenance(name)
    for key in ("repository", "path", "commit", "licence", "sha256", "licence_file"):
        assert prov[key], key
    assert len(prov["commit"]) == 40
    data = (DATA_DIR / MEASURED[name].file).read_bytes()
    assert hashlib.sha256(data).hexdigest() == prov["sha256"]
    assert (DATA_DIR / prov["licence_file"]).stat().st_size > 500
    p = measured_profile(name)
    # roughness: the least-squares line removed, x from 0
    assert p.x[0] == 0.0 and abs(np.polyfit(p.x, p.z, 1)[0]) < 1e-9
    assert p.meta["provenance"]["sha256"] == prov["sha256"]


def test_the_surveyed_road_is_the_one_of_the_source():
    """profile_1.txt of michalsorel/iri: 478 to 1022 m every 0.25 m; its IRI does not
    depend on the removed line (IRI is invariant to a grade)."""
    p = measured_profile("sorel-surveyed")
    assert p.x.size == 2177 and p.dx == 0.25 and p.meta["x0_source_m"] == 478.0
    raw = read_xz(DATA_DIR / "sorel_iri_profile_1.txt")
    assert iri(raw.z, raw.dx) == pytest.approx(iri(p.z, p.dx), rel=1e-9)


def test_a_changed_data_file_is_refused(monkeypatch, tmp_path):
    import roadbench.physics.measured as m

    for f in DATA_DIR.iterdir():
        (tmp_path / f.name).write_bytes(f.read_bytes())
    raw = (tmp_path / "sorel_iri_profile_1.txt").read_text()
    (tmp_path / "sorel_iri_profile_1.txt").write_text(raw.replace("583.1370", "583.1371", 1))
    monkeypatch.setattr(m, "DATA_DIR", tmp_path)
    with pytest.raises(ValueError, match="sha256"):
        m.measured_profile("sorel-surveyed")


def test_patch_laid_in_flat_and_road_for_drive():
    patch = measured_profile("belgian-block")
    road = lay_in_flat(patch, 50.0, 20.0, dx=0.005)
    assert road.length == pytest.approx(50.0) and road.dx == pytest.approx(0.005)
    flat = (road.x < 20.0) | (road.x > 30.0)
    assert np.all(road.z[flat] == 0.0)
    # inside, the patch less its end-to-end line
    u = np.array([21.0, 25.0, 29.5])
    line = np.interp(u - 20.0, [0, patch.length], [patch.z[0], patch.z[-1]])
    np.testing.assert_allclose(road.elevation(u), patch.elevation(u - 20.0) - line, atol=1e-12)
    r = road_for_drive("belgian-block", 140.0, 2.8)
    assert r.x[0] == pytest.approx(-2.8) and r.x[-1] >= 140.0 - 1e-9
    s = road_for_drive("sorel-surveyed", 140.0, 3.0, start=135.0)
    full = measured_profile("sorel-surveyed")
    np.testing.assert_allclose(s.z, full.elevation(s.x + 3.0 + 135.0))
    with pytest.raises(ValueError, match="does not fit"):
        road_for_drive("sorel-surveyed", 140.0, 3.0, start=450.0)


def test_cli_profiles_lists_fit_and_source(capsys, tmp_path):
    assert main(["profiles", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    for name in measured_names():
        line = next(ln for ln in out.splitlines() if ln.startswith(name + " "))
        assert provenance(name)["commit"][:10] in line and provenance(name)["licence"] in line
    written = read_profile(tmp_path / "sorel-surveyed.csv")
    assert iri(written.z, written.dx) == pytest.approx(
        iri(measured_profile("sorel-surveyed").z, 0.25), rel=1e-8)
    assert main(["profiles", str(tmp_path / "missing.crg")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not found" in err
