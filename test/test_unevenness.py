"""Unevenness generation: one-third octave spectrum in, random-phase profile out."""

import numpy as np
import pytest

from railvib_ros.track.unevenness import ISO_3095_LIMIT, Unevenness, default_levels, iso3095_levels


def _band_levels(x, r, centres):
    """One-third octave band levels (dB re 1 um) of r over its own length, by DFT.

    Independent of the generator: Parseval on the record's DFT, power summed over the wavenumber
    bins inside the IEC 61260-1 base-10 band edges centre * 10**(+-1/20).
    """
    n = r.size
    spec = np.fft.rfft(r) / n
    power = 2.0 * np.abs(spec) ** 2  # one-sided mean square per bin (no DC / Nyquist in bands)
    k = np.fft.rfftfreq(n, x[1] - x[0])  # cycles/m
    levels = []
    for lam in centres:
        inside = (k > 10 ** -0.05 / lam) & (k < 10 ** 0.05 / lam)
        levels.append(10 * np.log10(power[inside].sum() / 1e-12))
    return np.array(levels)


def test_default_spectrum_reproduced_in_every_band_over_its_length():
    # 0.5 dB per band is the brief's tolerance; with the sines on the record's DFT grid the
    # error is rounding only.
    rough = Unevenness.default(seed=3)
    x, r = rough.profile(200.0)
    got = _band_levels(x, r, rough.wavelengths_m)
    want = default_levels(rough.wavelengths_m)
    assert np.max(np.abs(got - want)) < 0.5


def test_default_level_at_sleeper_passing_wavelength_is_20_db():
    # Stated stand-in 4 + 20 lg(lambda / 0.1 m) at the exact 0.631 m band centre: 4 + 16 = 20
    # (railvib_ros.track.unevenness: 20.0 dB at 0.63 m, 54 dB at 31.5 m).
    rough = Unevenness.default()
    i = int(np.argmin(np.abs(np.asarray(rough.wavelengths_m) - 0.63)))
    assert rough.levels_db_re_1um[i] == pytest.approx(20.0, abs=1e-9)
    assert rough.levels_db_re_1um[-1] == pytest.approx(54.0, abs=1e-9)
    assert len(rough.wavelengths_m) == 26
    assert rough.wavelengths_m[0] == pytest.approx(0.1)
    assert rough.wavelengths_m[-1] == pytest.approx(31.62, rel=1e-3)


def test_user_table_with_nominal_wavelengths_is_reproduced():
    # The ISO 3095:2013 limit table, nominal wavelengths (0.315, 0.063 ...), as a user table.
    lam, lev = zip(*ISO_3095_LIMIT)
    rough = Unevenness(lam, lev, seed=7)
    x, r = rough.profile(50.0)
    got = _band_levels(x, r, rough.wavelengths_m)
    want = np.array(lev)[np.argsort(lam)]
    assert np.max(np.abs(got - want)) < 0.5


def test_same_seed_same_profile_other_seed_other_profile():
    a = Unevenness.default(seed=11).profile(30.0)[1]
    b = Unevenness.default(seed=11).profile(30.0)[1]
    c = Unevenness.default(seed=12).profile(30.0)[1]
    np.testing.assert_array_equal(a, b)
    assert np.corrcoef(a, c)[0, 1] < 0.5


def test_five_millimetre_sampling():
    x, r = Unevenness.default().profile(10.0)
    np.testing.assert_allclose(np.diff(x), 0.005, rtol=1e-9)
    assert x[-1] >= 10.0 and x.size == r.size


def test_profile_does_not_repeat_between_laps():
    # 4 laps of a 36 m circle: the profile over lap 2 must not be a copy of lap 1. A repeat
    # would give correlation 1; independent stretches of a broadband profile give |rho| << 1.
    x, r = Unevenness.default(seed=1).profile(4 * 36.0 + 10.0)
    n_lap = int(round(36.0 / 0.005))
    for lap in range(1, 4):
        a = r[:n_lap]
        b = r[lap * n_lap:(lap + 1) * n_lap]
        assert abs(np.corrcoef(a, b)[0, 1]) < 0.5
        assert np.max(np.abs(a - b)) > 0.1 * np.max(np.abs(a))


def test_bad_tables_are_rejected_with_the_parameter_named():
    with pytest.raises(ValueError, match="wavelengths_m"):
        Unevenness((0.1, 0.2), (10.0,))
    with pytest.raises(ValueError, match="wavelengths_m"):
        Unevenness((0.1, -0.2), (10.0, 12.0))
    with pytest.raises(ValueError, match="one-third octave"):
        Unevenness((0.1, 0.22), (10.0, 12.0))  # 0.22 m is 10 % from the 0.2 m centre
    with pytest.raises(ValueError, match="dx"):
        Unevenness.default().profile(10.0, dx=0.05)


def test_paper_default_lies_about_1_db_below_the_iso_3095_limit_with_its_slope():
    # As documented: ~1 dB below the ISO 3095:2013 limit over 0.1-0.4 m, same slope. The limit
    # (printed table) minus the stand-in at the shared band centres 0.1 ... 0.4 m.
    lam, lev = zip(*ISO_3095_LIMIT)
    lam, lev = np.array(lam), np.array(lev)
    sel = lam >= 0.1
    exact = 10.0 ** (np.round(10 * np.log10(lam[sel])) / 10.0)
    below = lev[sel] - default_levels(exact)
    assert np.all((below > 0.4) & (below < 1.4)) and abs(np.mean(below) - 1.0) < 0.2


@pytest.mark.parametrize("spectrum", ["paper", "iso3095"])
def test_named_spectrum_is_reproduced_in_every_band(spectrum):
    # The profile against its input spectrum, by the generator-independent DFT above; the
    # iso3095 reference is the printed table (0.04-0.4 m) and 17.1 + 20 lg(lambda/0.398 m)
    # above (the documented extension), written out here, not taken from the module.
    rough = Unevenness.named(spectrum, seed=4)
    x, r = rough.profile(400.0)
    lam = np.asarray(rough.wavelengths_m)
    if spectrum == "paper":
        want = 4.0 + 20.0 * np.log10(lam / 0.1)
        assert lam.size == 26
    else:
        table = dict((round(10 * np.log10(w)), v) for w, v in ISO_3095_LIMIT)
        want = np.array([table.get(round(10 * np.log10(w)), 17.1 + 20 * np.log10(w / 10 ** -0.4))
                         for w in lam])
        assert lam.size == 11 + 19 and lam[0] == pytest.approx(0.0398, rel=1e-3)
        assert lam[-1] == pytest.approx(31.62, rel=1e-3)
        # above 0.4 m: 20 dB per decade, continuous at 0.4 m
        assert want[lam > 0.45][0] - 17.1 == pytest.approx(2.0, abs=1e-9)
    got = _band_levels(x, r, lam)
    assert np.max(np.abs(got - want)) < 0.5  # as for the default spectrum
    np.testing.assert_allclose(rough.levels_db_re_1um, want, atol=1e-9)


def test_named_spectrum_rejects_unknown_names_and_misplaced_tables():
    with pytest.raises(ValueError, match=r"spectrum = 'iso' must be one of paper, iso3095"):
        Unevenness.named("iso")
    with pytest.raises(ValueError, match="required"):
        Unevenness.named("user")
    with pytest.raises(ValueError, match="only for 'user'"):
        Unevenness.named("paper", wavelengths_m=(0.1,), levels_db_re_1um=(1.0,))
    with pytest.raises(ValueError, match="ISO 3095"):
        iso3095_levels([0.02])
