"""DNV-ST-0111 Level 1 (master/studies/capability/level1.py) against the worked examples of an
independent implementation of the standard, closed forms and symmetry."""
from __future__ import annotations

import math

import numpy as np
import pytest

from master.studies import dnv
from master.studies.capability import level1 as L1


#: the test hull of transcription [A] (WilliamBoland1/Prosjektoppgave_Collab, HANDOVER.md section 4) and its
#: worked example at Beaufort 6, computed there by an implementation of its own: (X kN, Y kN, N kN.m) per load,
#: in the standard's frame (y to port, N bow to port)
A_HULL = L1.Hull(lpp=80.0, breadth=18.0, draught=6.0, a_f_wind=280.0, a_l_wind=700.0, x_l_air=12.0, a_l_current=490.0,
                 x_l_current=-1.5, los=86.0, x_los=-1.0, bow_angle_deg=math.degrees(math.atan(4.5 / 10.0)),
                 c_wl_aft=648.0 / (40.0 * 18.0))
A_BF6 = {0.0: {"wind": (-22.9, 0.0, 0.0), "current": (-2.2, 0.0, 0.0), "waves": (-24.6, 0.0, 0.0)},
         90.0: {"wind": (0.0, 73.5, 882.6), "current": (0.0, 84.8, -127.3), "waves": (-4.4, 128.0, -348.1)},
         180.0: {"wind": (22.9, 0.0, 0.0), "current": (2.2, 0.0, 0.0), "waves": (26.1, 0.0, 0.0)}}


@pytest.mark.parametrize("direction", [0.0, 90.0, 180.0])
def test_level1_loads_match_the_worked_example_of_an_independent_implementation(direction):
    """(L1)-(L3) at Beaufort 6 against [A]'s own numbers (kN, kN.m, to its 0.1), our frame's y and N
    being the standard's with the sign changed; and the total load to balance is 1.25 times the sum."""
    got = L1.loads(A_HULL, 13.8, direction)
    for part, (x, y, n) in A_BF6[direction].items():
        gx, gy, gn = (v / 1000.0 for v in got[part])
        assert gx == pytest.approx(x, abs=0.06) and -gy == pytest.approx(y, abs=0.06) and -gn == pytest.approx(n, abs=0.06)
    assert got["required"] == pytest.approx(tuple(-1.25 * v for v in got["total"]))


def test_level1_loads_are_port_starboard_mirrors():
    for d in (20.0, 75.0, 110.0, 165.0):
        a, b = L1.loads(A_HULL, 20.7, d)["total"], L1.loads(A_HULL, 20.7, 360.0 - d)["total"]
        assert b[0] == pytest.approx(a[0]) and b[1] == pytest.approx(-a[1]) and b[2] == pytest.approx(-a[2])


def test_ventilation_matches_the_worked_example_of_an_independent_implementation():
    """(L4) at beam seas against [A]'s numbers for its thrusters (HANDOVER.md section 4): beta_vent
    0.985 / 0.999 / 0.999 at Beaufort 6 and 0.725 / 0.861 / 0.883 at Beaufort 11 for a ducted
    azimuth (D 3 m, z 1.8 m, x -40 m, 377.52 kN) and two tunnels (D 2 m, z 2.5 m, x 31 and 28 m,
    135.77 and 126.89 kN)."""
    thr = [(L1.Thruster(-40.0, 5.5, "azimuth", 377520.0, 377520.0, diameter=3.0, z=1.8), 0.985, 0.725),
           (L1.Thruster(31.0, 0.0, "tunnel", 135770.0, 135770.0, diameter=2.0, z=2.5), 0.999, 0.861),
           (L1.Thruster(28.0, 0.0, "tunnel", 126890.0, 126890.0, diameter=2.0, z=2.5), 0.999, 0.883)]
    for t, bf6, bf11 in thr:
        for wind, want in ((13.8, bf6), (32.6, bf11)):
            env = dnv.environment(wind)
            got = L1.ventilation_factor(t, A_HULL, env["Hs"], env["Tp"], 90.0, t.t_ahead)
            assert got == pytest.approx(want, abs=0.0015)
    bare = L1.Thruster(0.0, 0.0, "tunnel", 1e5, 1e5)
    assert L1.ventilation_factor(bare, A_HULL, 5.0, 10.0, 90.0, 1e5) == 1.0  # no D and z: not applied


def test_level1_margin_of_a_tunnel_and_an_azimuth_against_closed_form():
    """One tunnel against a pure sway load: s = 0.9 T / |Y|; an azimuth against any pure force:
    s = 0.9 T / |F| within the inscribed 64-gon's cos(pi/64); a failed thruster gives nothing."""
    hull = A_HULL
    tun = L1.Vessel(hull, (L1.Thruster(0.0, 0.0, "tunnel", 2e5, 2e5, alpha0=math.pi / 2),))
    assert L1.margin(tun, (0.0, 1e5, 0.0), 0.0, 0.0) == pytest.approx(1.8, rel=1e-9)
    assert L1.margin(tun, (0.0, -1e5, 0.0), 0.0, 0.0) == pytest.approx(1.8, rel=1e-9)
    assert L1.margin(tun, (1e5, 0.0, 0.0), 0.0, 0.0) == 0.0
    assert L1.margin(tun, (0.0, 1e5, 0.0), 0.0, 0.0, failed=[1]) == 0.0
    shaft = L1.Vessel(hull, (L1.Thruster(0.0, 0.0, "shaft", 2e5, 1.3e5),))
    assert L1.margin(shaft, (-1e5, 0.0, 0.0), 0.0, 0.0) == pytest.approx(0.9 * 1.3, rel=1e-9)  # astern
    az = L1.Vessel(hull, (L1.Thruster(0.0, 0.0, "azimuth", 2e5, 2e5),))
    for ang in np.radians([0.0, 17.0, 45.0, 100.0]):
        s = L1.margin(az, (1e5 * math.cos(ang), 1e5 * math.sin(ang), 0.0), 0.0, 0.0)
        assert 1.8 * math.cos(math.pi / 64) - 1e-9 <= s <= 1.8 + 1e-9


def test_level1_power_reserve_limits_the_thrust_to_its_closed_form():
    """A tunnel of P_B = 1000 kW on a group of 800 kW: 90 % usable [3.12.3], P = P_B r^1.5, so
    r = 0.72^(2/3) and s = 0.9 T r / |Y| (the chords of r^1.5 lie above it: at most 0.2 % lower)."""
    t = L1.Thruster(0.0, 0.0, "tunnel", 2e5, 2e5, alpha0=math.pi / 2, power_kw=1000.0, power_group="swbd")
    v = L1.Vessel(A_HULL, (t,), power={"swbd": 800.0})
    want = 1.8 * 0.72 ** (2.0 / 3.0)
    assert want * 0.997 <= L1.margin(v, (0.0, 1e5, 0.0), 0.0, 0.0) <= want + 1e-9
    assert L1.margin(L1.Vessel(A_HULL, (t,), power={"swbd": 2000.0}), (0.0, 1e5, 0.0), 0.0, 0.0) == \
        pytest.approx(1.8, rel=1e-6)  # enough power: the thrust limits


def test_summary_numbers_bow_sector_includes_its_edges():
    dirs = [float(d) for d in range(0, 360, 30)]
    intact = [9, 8, 6, 5, 7, 9, 11, 9, 7, 5, 6, 8]
    worst = [8, 5, 3, 2, 4, 8, 10, 8, 4, 2, 3, 6]
    s = L1.summary_numbers(dirs, intact, worst)
    assert s == {"A": 8, "B": 5, "C": 5, "D": 2}  # A, C over 330, 0, 30
    assert L1.notation(1, s) == "DP capability-L1(8, 5, 5, 2)"
    assert L1.notation(3, L1.summary_numbers(dirs, intact, None)) == "DP capability-L3(8, 5, NA, NA)"
