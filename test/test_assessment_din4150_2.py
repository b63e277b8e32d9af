"""DIN 4150-2 rules against the public sources that state them.

DIN 4150-2:1999's own text was not available here. Each rule below is tested against a public
summary of it, cited beside the test; the expected values are worked out by hand from the rule
as the source words it (none is taken from the code's output):

* akustikbuero.de/glossar/din-4150-2/: Takte of 30 s, KB_FTi their maxima, "Takte mit einem
  Maximalwert von KB < 0,1 werden mit dem Wert 0 belegt"; KB_FTr is the "über die
  Beurteilungszeit (Tag bzw. Nacht) ermittelte Taktmaximal-Effektivwert unter
  Berücksichtigung eines Gewichtsfaktors für Einwirkungen, die in den Ruhezeiten auftreten".
* hlnug.de/themen/erschuetterungen/beurteilung/einwirkungen-auf-menschen-in-gebaeude: T_r
  tags 16 h, nachts 8 h; T_e2, the exposure in the rest periods "werktags von 6:00 bis 7:00
  Uhr und 19:00 bis 22:00 Uhr, sonn- und feiertags von 6:00 bis 22:00 Uhr"; "für Straßen- und
  Schienenverkehr ist Te2 = 0 zu setzen".
* The guide-value tables of Metra (backup.mmf.de/vm-doc/anhaltswerte.htm) and innomic
  (innomic.com/fileadmin/VibroMatrix_Doku_HTML/anhaltswerte.htm) for railway traffic.

Not found in any source: the value of the rest-period weight (2, as recalled); that test is
labelled so.
"""

import datetime

import numpy as np
import pytest

from railvib_ros import analysis as a  # the public names of all the standards

UTC = datetime.timezone.utc


def _stamp(*ymdhms, utc_offset=0.0):
    """Site-clock stamp (s since the epoch, UTC) of a local time UTC + utc_offset h."""
    tz = datetime.timezone(datetime.timedelta(hours=utc_offset))
    return datetime.datetime(*ymdhms, tzinfo=tz).timestamp()


def test_a_takt_of_exactly_0p1_counts_below_it_zero():
    # akustikbuero: Takte with a maximum KB < 0.1 are set to 0, so 0.1 itself counts:
    # KB_FTm of (0.1, 0.3) = sqrt((0.1² + 0.3²)/2); of (0.0999, 0.3) = sqrt(0.3²/2)
    assert a.kb_ftm([0.1, 0.3]) == pytest.approx(np.sqrt((0.01 + 0.09) / 2), rel=1e-12)
    assert a.kb_ftm([0.0999, 0.3]) == pytest.approx(np.sqrt(0.09 / 2), rel=1e-12)
    # the site's running values by the same rule: two night Takte, 0.1 and 0.4
    k = int(_stamp(2026, 12, 17, 23, 0, 0) // 30)
    site = a.SiteTakte(1)
    site.add([k, k + 1], [[0.1], [0.4]])
    np.testing.assert_allclose(site.kb_ftm, [np.sqrt((0.01 + 0.16) / 2)], rtol=1e-12)
    np.testing.assert_allclose(site.kb_ftr, [np.sqrt(30 * (0.01 + 0.16) / 28800)],
                               rtol=1e-12)


@pytest.mark.parametrize("period, t_r", [("day", 16 * 3600.0), ("night", 8 * 3600.0)])
def test_kb_ftr_is_the_takt_rms_over_the_whole_assessment_time(period, t_r):
    # akustikbuero: KB_FTr is the Taktmaximal-Effektivwert over the assessment time, T_r
    # 16 h by day and 8 h by night (hlnug): the rms of the Takt maxima over all T_r / 30 s
    # Takte of the period, the Takte without a train being 0. 40 trains of two Takte each
    # (0.3 and 0.2; 0.05 counts as 0): sqrt(40 (0.3² + 0.2²) / (T_r / 30 s))
    n_takte = t_r / 30.0
    want = np.sqrt(40 * (0.09 + 0.04) / n_takte)
    train = [0.3, 0.2, 0.05]
    got = a.kb_ftr([a.exposure(train, count=40)], period, source="rail")
    assert got == pytest.approx(want, rel=1e-12)
    # the same from the Takte themselves, padded with the period's empty Takte
    takte = np.zeros(int(n_takte))
    takte[:120] = np.tile(train, 40)
    assert a.kb_ftm(takte) == pytest.approx(want, rel=1e-12)


# (local time, rest period?) by the hlnug rule; 2026-12-17 is a Thursday, 19 a Saturday (a
# Werktag), 20 a Sunday (datetime's weekday() is the check below)
REST_CASES = [
    ((2026, 12, 17, 5, 59, 30), False),        # night
    ((2026, 12, 17, 6, 0, 0), True),
    ((2026, 12, 17, 6, 59, 30), True),
    ((2026, 12, 17, 7, 0, 0), False),
    ((2026, 12, 17, 12, 0, 0), False),
    ((2026, 12, 17, 18, 59, 30), False),
    ((2026, 12, 17, 19, 0, 0), True),
    ((2026, 12, 17, 21, 59, 30), True),
    ((2026, 12, 17, 22, 0, 0), False),         # night
    ((2026, 12, 19, 6, 30, 0), True),          # Saturday: a working day
    ((2026, 12, 19, 12, 0, 0), False),
    ((2026, 12, 20, 5, 59, 30), False),        # Sunday, still night
    ((2026, 12, 20, 6, 0, 0), True),
    ((2026, 12, 20, 12, 0, 0), True),
    ((2026, 12, 20, 21, 59, 30), True),
    ((2026, 12, 20, 22, 0, 0), False),
    ((2026, 12, 21, 12, 0, 0), False),         # Monday
]


@pytest.mark.parametrize("utc_offset", [0.0, 1.0, -5.5])
def test_rest_periods_by_local_time_and_weekday(utc_offset):
    assert [datetime.date(2026, 12, d).weekday() for d in (17, 19, 20, 21)] == [3, 5, 6, 0]
    for local, rest in REST_CASES:
        t = _stamp(*local, utc_offset=utc_offset)
        assert a.rest_period(t, utc_offset) is rest, local
    ts = [_stamp(*local, utc_offset=utc_offset) for local, _ in REST_CASES]
    np.testing.assert_array_equal(a.rest_period(ts, utc_offset),
                                  [rest for _, rest in REST_CASES])


def test_rest_period_takte_weighted_in_general_not_for_railway_traffic():
    # one Takt at 06:30 on a Thursday (a rest period) with KB_FTi 0.4, one at noon with 0.3.
    # Railway traffic (hlnug: T_e2 = 0): sqrt(30 (0.4² + 0.3²) / 16 h). General sources:
    # the rest-period Takt weighted (the weighting sourced; its value 2 AS RECALLED, no
    # public source found states it): sqrt(30 (2·0.4² + 0.3²) / 16 h)
    t_rest, t_noon = _stamp(2026, 12, 17, 6, 30, 0), _stamp(2026, 12, 17, 12, 0, 0)
    ks = [int(t_rest // 30), int(t_noon // 30)]
    rail_want = np.sqrt(30 * (0.16 + 0.09) / 57600)
    general_want = np.sqrt(30 * (2 * 0.16 + 0.09) / 57600)
    for source, want in (("rail", rail_want), ("light_rail", rail_want),
                         ("general", general_want)):
        site = a.SiteTakte(1, source=source)
        site.add(ks, [[0.4], [0.3]])
        np.testing.assert_allclose(site.kb_ftr, [want], rtol=1e-12, err_msg=source)
        events = [a.Exposure(0.4, 30.0, True), a.Exposure(0.3, 30.0, False)]
        assert a.kb_ftr(events, "day", source) == pytest.approx(want, rel=1e-12), source
    # at night there is no rest period: the same Takte an hour after 22:00 count once
    k = int(_stamp(2026, 12, 17, 23, 0, 0) // 30)
    site = a.SiteTakte(1, source="general")
    site.add([k], [[0.4]])
    assert not site.rest_takte.any()
    np.testing.assert_allclose(site.kb_ftr, [np.sqrt(30 * 0.16 / 28800)], rtol=1e-12)
    # a rest period on the site's local clock: 06:30 local at UTC+1 is 05:30 UTC
    t_cet = _stamp(2026, 12, 17, 6, 30, 0, utc_offset=1.0)
    site = a.SiteTakte(1, utc_offset=1.0, source="general")
    site.add([int(t_cet // 30)], [[0.4]])
    assert site.rest_takte.tolist() == [True]
    with pytest.raises(ValueError, match="source = 'tram'"):
        a.SiteTakte(1, source="tram")
    with pytest.raises(ValueError, match="source = 'tram'"):
        a.kb_ftr(events, "day", "tram")


# Metra / innomic guide-value tables, (A_u, A_o, A_r) by day and by night per area category
# (1 industrial ... 5 special): "Schienenverkehr (außer ÖPNV)" and "Schienenverkehr (ÖPNV)"
RAIL_TABLE = {1: ((0.4, 6, 0.2), (0.3, 0.6, 0.15)), 2: ((0.3, 6, 0.15), (0.2, 0.6, 0.1)),
              3: ((0.2, 5, 0.1), (0.15, 0.6, 0.07)), 4: ((0.15, 3, 0.07), (0.1, 0.6, 0.05)),
              5: ((0.1, 3, 0.05), (0.1, 0.6, 0.05))}
OPNV_TABLE = {1: ((0.6, 6, 0.3), (0.45, 0.6, 0.225)), 2: ((0.45, 6, 0.225), (0.3, 0.6, 0.15)),
              3: ((0.3, 5, 0.15), (0.225, 0.6, 0.105)),
              4: ((0.225, 3, 0.105), (0.15, 0.6, 0.075)),
              5: ((0.15, 3, 0.075), (0.15, 0.6, 0.075))}


@pytest.mark.parametrize("source, table", [("rail", RAIL_TABLE), ("light_rail", OPNV_TABLE)])
def test_railway_guide_values_as_the_tables_print_them(source, table):
    for area, (day, night) in table.items():
        # printed to three figures: 1e-12 relative is rounding of 1.5 x Table 1's values
        np.testing.assert_allclose(a.guide_values(area, "day", source), day, rtol=1e-12)
        np.testing.assert_allclose(a.guide_values(area, "night", source), night, rtol=1e-12)
