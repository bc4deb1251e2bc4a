"""The ground case (taxi) of an airframe from modal data: the ``[airframe]``
table's ``gear.<leg>.grid`` and the ground basic forms by component-mode
synthesis (:func:`epw_mmae.structure.airframe.ground_forms`).

The built-in example as its own modal data (``beam_modal_data``, the twin of
``tests/test_airframe.py``) with its **complete** basis (every elastic mode of
the independent DOFs, ``export-modal --modes all``) must stand on its gear
as the beam builder's ground case does: the synthesis is then an exact
change of coordinates.  "Exact" is bounded by the beam builder's own
round-off on the ground: its heave mode (0.874 Hz) is 7.8e-9 from the same
(K, M) solved in x87 long double (:func:`test_the_synthesis_against_long_double`),
the synthesis's 1.1e-9; hence 1e-8 below, not 1e-12.  With a truncated
basis the frequencies are Rayleigh-Ritz values: from above, and decreasing
as modes are added (nested bases); the measured errors are in
``docs/user/nastran.md``.  No pyNastran here.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from epw_mmae import AircraftError, build_structural_model, example_aircraft, load_aircraft
from epw_mmae.aircraft import AircraftModelError, example_path
from epw_mmae.frequency import runway_transfer
from epw_mmae.modal_data import write_modal_data
from epw_mmae.statespace import build_model
from epw_mmae.stepping import DiscreteStepper
from epw_mmae.structure.beam_modal import airframe_table, beam_modal_data, table_toml

ROOT = Path(__file__).resolve().parents[1]
RUNWAY = ("runway.h_nose", "runway.h_main")
OUTPUTS = ("outer.wing_section.M_x", "wing_root.M_x", "inner.pylon_root.F_y", "outer.cm.a_y")


def _twin(folder: Path, n_modes, table_edit=None, data_edit=None, name=None) -> Path:
    """The example aircraft file with an [airframe] over its own modal data
    with ``n_modes`` elastic modes (``"all"``: the complete basis)."""
    ac = example_aircraft()
    data = beam_modal_data(ac, n_modes)
    if data_edit is not None:
        data = data_edit(data)
    npz = f"beam_{n_modes}.npz" if name is None else f"{name}.npz"
    write_modal_data(folder / npz, data)
    table = airframe_table(ac, npz)
    if table_edit is not None:
        table = table_edit(table)
    p = folder / (f"ac_{n_modes}.toml" if name is None else f"{name}.toml")
    p.write_text(example_path().read_text(encoding="utf-8") + "\n" + table_toml(table),
                 encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("ground")


@pytest.fixture(scope="module")
def complete(folder):
    return _twin(folder, "all")


@pytest.fixture(scope="module")
def ground_models(complete):
    """The ground models at 10 m/s of the built-in aircraft and of its complete twin."""
    return (build_model(example_aircraft(), "ground", V=10.0),
            build_model(load_aircraft(complete), "ground", V=10.0))


def _rel(a, b) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(a))


def test_the_complete_twin_on_its_gear_is_the_built_in_ground_case(ground_models):
    ref, twin = ground_models
    f1, f2 = ref.structural.forms, twin.structural.forms
    assert f1.n_h == f2.n_h == 30 and set(f2.kind) == {"elastic"}
    assert np.abs(f2.f_hz / f1.f_hz - 1.0).max() <= 1e-8       # measured 6.7e-9 (the heave)
    s1, s2 = ref.system(), twin.system()
    assert (s1.state_names, s1.input_names, s1.output_names) == \
        (s2.state_names, s2.input_names, s2.output_names)
    assert set(RUNWAY) <= set(s1.input_names)
    for k in ("A", "B", "C", "D"):
        a, b = getattr(s1, k), getattr(s2, k)
        assert np.linalg.norm(a) > 0.0, k           # on the ground D (tyre forces) is not 0
        # measured: A 3.9e-9, B 3.2e-10, C 6.1e-11, D 4.4e-10
        assert np.linalg.norm(a - b) <= 1e-8 * np.linalg.norm(a), k
    # the damping: modal zeta on every ground mode plus the oleo dampers projected
    assert _rel(f1.D_hh, f2.D_hh) <= 1e-8
    assert np.abs(f1.D_hh - np.diag(np.diag(f1.D_hh))).max() > 1e-3 * np.abs(f1.D_hh).max()
    # the tones' names (the gear's energy is its own category), masses
    scale = np.abs(f1.K_hh).max()
    assert set(f2.K_cat_hh) - {"airframe"} == set(f1.K_cat_hh) and "gear" in f1.K_cat_hh
    for c in f1.K_cat_hh:
        assert np.abs(f1.K_cat_hh[c] - f2.K_cat_hh[c]).max() <= 1e-9 * scale, c
    m1, m2 = ref.structural.modes(f_max_hz=None), twin.structural.modes(f_max_hz=None)
    assert [(m.label, m.engine) for m in m1] == [(m.label, m.engine) for m in m2]
    assert "GEAR1" in {m.label for m in m2}
    assert abs(f1.mass - f2.mass) <= 1e-12 * f1.mass
    l1, l2 = ref.structural.loads, twin.structural.loads
    for n in l1.names:
        assert _rel(l1.L_qdd[n], l2.L_qdd[n]) <= 1e-8, n


def _bump(s):
    """A 2 m, 4 cm cosine bump [m] at distance ``s`` [m] along the runway."""
    return np.where((s > 0) & (s < 2.0), 0.02 * (1 - np.cos(np.pi * s)), 0.0)


#: [1] of each output's peak: the twin's taxi outputs against the built-in's
#: (measured 2.0e-8, inner.wing_section.M_x, in both tests; the built-in's own
#: ground heave is 7.8e-9 from its exact frequency, a phase error that grows
#: with time: 4.3e-9 over the first 6 s with the bump met 0.5 s later)
TAXI_RTOL = 5e-8


def test_the_complete_twin_taxis_as_the_built_in(ground_models):
    """Zero-order-hold stepping (what both FMUs run) over a runway bump
    under both legs, the main gear meeting it a wheelbase later: every
    output within TAXI_RTOL of its peak."""
    ref, twin = ground_models
    ac = example_aircraft()
    h, n, V = 0.01, 300, 10.0
    t = np.arange(n + 1) * h
    x = V * t - 1.0
    u = np.column_stack([_bump(x), _bump(x - ac.wheelbase)])
    y = []
    for m in (ref, twin):
        sys_ = m.system()
        st = DiscreteStepper(sys_, RUNWAY)
        rows = [sys_.index("output", o) for o in OUTPUTS]
        rec = [st.outputs(u[0])[rows]]
        for k in range(n):
            st.step(u[k], h)
            rec.append(st.outputs(u[k + 1])[rows])
        y.append(np.array(rec))
    peak = np.abs(y[0]).max(axis=0)
    assert np.all(peak > 0.0)
    assert np.all(np.abs(y[1] - y[0]).max(axis=0) <= TAXI_RTOL * peak), \
        np.abs(y[1] - y[0]).max(axis=0) / peak


def _long_double_frequencies(n: int = 4) -> np.ndarray:
    """The ``n`` lowest ground frequencies [Hz] of the beam builder's (K, M)
    (the double matrices taken as exact) in x87 long double: its reduction
    (surge held at its support DOF, the mass projected off surge, diagonal
    scaling), a Cholesky factor and block inverse iteration, then
    Rayleigh quotients of the flexibility, all in long double."""
    from epw_mmae.structure.model import build_structure
    from epw_mmae.structure.modes import rigid_body_modes, support_dofs

    LD = np.longdouble
    st = build_structure(example_aircraft(), "ground")
    R, names = rigid_body_modes(st)
    f = np.setdiff1d(np.arange(len(st.K)), support_dofs(st, names))
    K, M, R = st.K.astype(LD), st.M.astype(LD), R.astype(LD)
    MR = M @ R
    Mt = (M - MR @ MR.T / (R.T @ MR))[np.ix_(f, f)]
    d = 1 / np.sqrt(np.diag(K)[f])
    A = K[np.ix_(f, f)] * d[:, None] * d[None, :]
    Mt = Mt * d[:, None] * d[None, :]
    m = len(A)
    L, W = np.zeros_like(A), A.copy()
    for j in range(m):
        L[j, j] = np.sqrt(W[j, j])
        L[j + 1:, j] = W[j + 1:, j] / L[j, j]
        W[j + 1:, j + 1:] -= np.outer(L[j + 1:, j], L[j + 1:, j])

    def solve(b):
        y = np.zeros_like(b)
        for i in range(m):
            y[i] = (b[i] - L[i, :i] @ y[:i]) / L[i, i]
        x = np.zeros_like(b)
        for i in range(m - 1, -1, -1):
            x[i] = (y[i] - L[i + 1:, i] @ x[i + 1:]) / L[i, i]
        return x

    X = np.random.default_rng(1).standard_normal((m, n + 2)).astype(LD)
    for _ in range(80):
        X = np.column_stack([solve(Mt @ X[:, k]) for k in range(X.shape[1])])
        for k in range(X.shape[1]):
            for q in range(k):
                X[:, k] -= (X[:, q] @ (Mt @ X[:, k])) * X[:, q]
            X[:, k] /= np.sqrt(X[:, k] @ (Mt @ X[:, k]))
    Y = np.column_stack([solve(Mt @ X[:, k]) for k in range(X.shape[1])])
    C = X.T @ Mt @ Y
    _, V = np.linalg.eigh(0.5 * (C + C.T).astype(float))
    mus = []
    for k in range(V.shape[1]):
        x = X @ V[:, k].astype(LD)
        mus.append((x @ (Mt @ solve(Mt @ x))) / (x @ (Mt @ x)))
    mu = np.sort(np.array(mus))[::-1][:n]
    return 1 / np.sqrt(mu) / (2 * np.pi)


@pytest.mark.skipif(np.finfo(np.longdouble).eps > 1e-18, reason="no extended long double")
def test_the_synthesis_against_long_double(ground_models):
    """The floor of the comparison above: the beam builder's ground heave is
    7.8e-9 from the long-double solution of its own (K, M), the synthesis
    from the complete basis 1.1e-9 (measured; first four modes)."""
    ref, twin = ground_models
    f_ld = _long_double_frequencies(4)
    e_beam = np.abs(ref.structural.forms.f_hz[:4] / f_ld - 1.0).astype(float)
    e_cms = np.abs(twin.structural.forms.f_hz[:4] / f_ld - 1.0).astype(float)
    assert e_cms.max() <= 3e-9, e_cms
    assert e_beam.max() <= 1e-8, e_beam


def test_truncated_bases_converge_from_above(folder, ground_models):
    """Rayleigh-Ritz: each ground frequency of a truncated basis is an upper
    bound, decreasing as modes are added (the lowest 30, 60, 120 elastic
    modes are nested); the taxi bending PSD converges with them."""
    ref, complete = ground_models
    ac = example_aircraft()
    f = np.linspace(0.1, 20.0, 2000)

    def peak(model):
        H = runway_transfer(model.system(), f, ["outer.wing_section.M_x"], ac.wheelbase, 10.0)
        return float((np.abs(H[:, 0]) ** 2 / f ** 2).max())      # Houbolt G ~ 1/f^2

    f_prev = None
    err_f, err_psd = [], []
    for n in (30, 60, 120):
        m = build_model(load_aircraft(_twin(folder, n)), "ground", V=10.0)
        fn = m.structural.forms.f_hz
        assert np.all(fn >= complete.structural.forms.f_hz * (1.0 - 1e-9)), n
        if f_prev is not None:
            assert np.all(fn <= f_prev * (1.0 + 1e-9)), n
        f_prev = fn
        err_f.append(float(np.abs(fn / ref.structural.forms.f_hz - 1.0).max()))
        err_psd.append(abs(peak(m) / peak(ref) - 1.0))
    # measured: frequencies 3.5e-4, 5.7e-5, 2.5e-6; PSD peak 5.8e-4, 4.2e-5, 1.6e-6
    assert err_f[0] > err_f[1] > err_f[2] and err_f[0] < 1e-3 and err_f[2] < 1e-5, err_f
    assert err_psd[0] > err_psd[1] > err_psd[2] and err_psd[0] < 2e-3, err_psd


def test_a_stiff_airframe_stands_on_its_gear_as_a_rigid_body(folder):
    """The elastic modes of the file 1e4 times higher: the four lowest ground
    modes (heave, pitch, the wheel hops) and their damping are those of the
    rigid half aircraft on its two legs, a 4-DOF model written here from the
    mass, the pitch inertia about the centre of mass and the legs' stations
    (undamped frequencies, and the damped roots with the oleo dampers only)."""
    def stiff(d):
        d = dict(d)
        d["f_hz"] = np.where(d["rigid"], 0.0, 1e4 * d["f_hz"])
        d["gen_stiffness"] = d["gen_stiffness"] * 1e8
        return d

    p = _twin(folder, 30, data_edit=stiff, name="stiff")
    ac = dataclasses.replace(load_aircraft(p), modal_damping=0.0)
    forms = build_structural_model(ac, "ground").forms
    fl = build_structural_model(ac, "flight").forms
    m, I_cg, x_cg = fl.mass, fl.M_hh[1, 1], fl.cg[0]
    legs = ac.gear
    Mq = np.diag([m, I_cg] + [g.unsprung_mass for g in legs])
    K4, C4 = np.zeros((4, 4)), np.zeros((4, 4))
    for k, g in enumerate(legs):
        e = np.zeros(4)
        e[:2] = (1.0, g.x - x_cg)            # the attach grid's vertical motion
        e[2 + k] = -1.0
        K4 += g.oleo_stiffness * np.outer(e, e)
        C4 += g.oleo_damping * np.outer(e, e)
        K4[2 + k, 2 + k] += g.tyre_stiffness
    from scipy.linalg import eigh, eigvals

    f4 = np.sqrt(eigh(K4, Mq, eigvals_only=True)) / (2 * np.pi)
    # measured 2.2e-9 (the elastic modes' share), and 2.1e-7 for the damped roots
    assert np.abs(forms.f_hz[:4] / f4 - 1.0).max() <= 1e-8, (forms.f_hz[:4], f4)

    def roots(M_, C_, K_):
        n = len(M_)
        A = np.block([[np.zeros((n, n)), np.eye(n)],
                      [-np.linalg.solve(M_, K_), -np.linalg.solve(M_, C_)]])
        return np.sort_complex(eigvals(A))

    r4 = roots(Mq, C4, K4)
    rh = roots(forms.M_hh, forms.D_hh, forms.K_hh)
    near = [rh[np.argmin(np.abs(rh - z))] for z in r4]
    assert np.abs(np.array(near) - r4).max() <= 1e-6 * np.abs(r4).max()


def _problems(excinfo) -> str:
    return "\n".join(excinfo.value.problems)


def test_bad_gear_mappings_are_named_together(folder):
    def bad(t):
        t = json.loads(json.dumps(t))
        t["gear"] = {"nose": {"grid": 99999, "colour": "red"}, "tail": {"grid": 3}}
        return t

    with pytest.raises(AircraftError) as ei:
        load_aircraft(_twin(folder, 30, table_edit=bad, name="bad1"))
    msg = _problems(ei)
    assert "airframe.gear.nose.grid: GRID 99999 not in 'bad1.npz'" in msg
    assert "airframe.gear.nose.colour: unknown key" in msg
    assert "airframe.gear.tail: no such gear leg (the aircraft file's [[gear]] legs: " \
           "['nose', 'main'])" in msg
    assert "airframe.gear.main: missing (a table with grid" in msg

    def twice(t):
        t = json.loads(json.dumps(t))
        t["gear"]["main"]["grid"] = t["gear"]["nose"]["grid"]
        t["gear"]["nose"]["note"] = "an oleo"
        return t

    with pytest.raises(AircraftError, match=r"airframe.gear.main.grid: GRID \d+ is also "
                                            r"airframe.gear.nose.grid"):
        load_aircraft(_twin(folder, 30, table_edit=twice, name="bad2"))

    def not_an_id(t):
        t = json.loads(json.dumps(t))
        t["gear"]["nose"]["grid"] = "4"
        t["gear"]["main"] = 18
        return t

    with pytest.raises(AircraftError) as ei:
        load_aircraft(_twin(folder, 30, table_edit=not_an_id, name="bad3"))
    msg = _problems(ei)
    assert "airframe.gear.nose.grid: '4' is not an id" in msg
    assert "airframe.gear.main: 18 is not a table" in msg


def test_a_gear_grid_off_the_legs_station_is_refused(folder):
    """The runway reaches each leg at its x (the wheelbase delay): the grid
    must be there; flight is not concerned."""
    def moved(t):
        t = json.loads(json.dumps(t))
        t["gear"]["nose"]["grid"] += 1           # the next fuselage node aft
        return t

    ac = load_aircraft(_twin(folder, 30, table_edit=moved, name="moved"))
    with pytest.raises(AircraftModelError, match=r"airframe.gear.nose.grid: GRID \d+ at x = "
                                                 r"[-\d.]+ m is [\d.]+ m from the nose leg's "
                                                 r"x = -8 m"):
        build_structural_model(ac, "ground")
    build_structural_model(ac, "flight")
    with pytest.raises(AircraftModelError, match=r"n_modes: 40 is out of range \(allowed: 1 .. "
                                                 r"34, the modes of the airframe's modal data "
                                                 r"on its landing gear"):
        build_structural_model(load_aircraft(_twin(folder, 30)), "ground", n_modes=40)


def test_export_modal_writes_the_complete_basis(tmp_path):
    """``export-modal --modes all``: every elastic mode of the independent
    DOFs (381 of the example, less surge, plunge and pitch), the gear grids
    in the table; a count is checked."""
    r = subprocess.run([sys.executable, "-m", "harness", "export-modal", "--out", "af",
                        "--modes", "all"], capture_output=True, text=True, cwd=tmp_path,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    files = json.loads(r.stdout)
    from epw_mmae.modal_data import read_modal_data

    d = read_modal_data(tmp_path / files["modal_file"])
    assert int((~d["rigid"]).sum()) == 378 and int(d["rigid"].sum()) == 2
    ac = load_aircraft(tmp_path / files["aircraft"])
    assert set(ac.airframe.gear) == {"nose", "main"}
    r = subprocess.run([sys.executable, "-m", "harness", "export-modal", "--out", "af",
                        "--modes", "0"], capture_output=True, text=True, cwd=tmp_path,
                       timeout=600)
    assert r.returncode == 2 and "--modes: '0' is not allowed" in r.stderr


def test_both_fmus_taxi_the_complete_twin(complete, fmu, tmp_path):
    """The Python FMU given the twin (``aircraft`` parameter, ``on_ground``)
    and the native FMU exported with ``--on-ground --aircraft`` of it answer
    a runway bump as the Python FMU of the built-in aircraft on the ground."""
    from epw_mmae.interface import fmu_outputs

    from harness.fmu_run import simulate

    outs = [c.name for c in fmu_outputs()]
    ac = example_aircraft()
    h, T, V = 0.01, 3.0, 10.0
    t = np.arange(0.0, T + 1e-9, h)
    runway = {"runway.h_nose": (t, _bump(V * t - 1.0)),
              "runway.h_main": (t, _bump(V * t - 1.0 - ac.wheelbase))}
    on = {"V": V, "on_ground": True}
    ref = simulate(T, h, outs, inputs=runway, parameters=on, fmu=fmu)
    py = simulate(T, h, outs, inputs=runway, parameters={**on, "aircraft": str(complete)},
                  fmu=fmu)
    r = subprocess.run([sys.executable, str(ROOT / "build_fmu.py"), "--native", "--dest",
                        str(tmp_path), "--aircraft", str(complete), "--on-ground", "--V", "10"],
                       cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    native = simulate(T, h, outs, inputs=runway, fmu=tmp_path / "EnginePylonWingNative.fmu")
    worst = {}
    for name, got in (("python", py), ("native", native)):
        worst[name] = max(float(np.abs(got[n] - ref[n]).max() / np.abs(ref[n]).max())
                          for n in outs if np.abs(ref[n]).max() > 0.0)
    assert min(np.abs(ref[n]).max() for n in ("wing_root.M_x", "outer.wing_section.M_x")) > 0.0
    assert max(worst.values()) < TAXI_RTOL, worst


def test_a_campaign_taxis_the_complete_twin(complete, tmp_path):
    """A campaign with ``taxi.enabled`` on the twin (allowed: it maps its
    gear): the taxi case's peaks (k_sigma times the RMS of each output,
    about the 1 g loads) are the built-in's (measured 1.8e-9)."""
    from campaign_helpers import tiny_campaign

    from harness.campaign.cases import run_case
    from harness.campaign.spec import expand_cases, load_campaign

    p = tiny_campaign(tmp_path, two_mounts=False, gradients=(20.0,))
    twin = tmp_path / "twin.toml"
    twin.write_text(p.read_text(encoding="utf-8").replace(
        "[campaign]\n", f"[campaign]\naircraft = {str(complete)!r}\n"), encoding="utf-8")
    (a,) = [k for k in expand_cases(load_campaign(p)) if k.type == "taxi"]
    c2 = load_campaign(twin)
    (b,) = [k for k in expand_cases(c2) if k.type == "taxi"]
    r1, r2 = run_case(a.definition, None), run_case(b.definition, c2.aircraft_text)
    assert r1["peaks"].keys() == r2["peaks"].keys() and len(r1["peaks"]) >= 30
    for n, pk in r1["peaks"].items():
        scale = max(abs(pk["max"]), abs(pk["min"]))
        assert scale > 0.0, n
        for k in ("max", "min"):
            assert abs(r2["peaks"][n][k] - pk[k]) <= 1e-8 * scale, (n, k)


def test_modes_with_a_surge_part_fly_but_do_not_stand(folder):
    """Surge, the rigid motion the gear leaves free, is not a coordinate of
    the synthesis: an elastic mode of the file that carries some (here 0.3 m
    along x at every grid, still M-orthogonal to the others) would be held
    by it, so the ground case refuses the file, naming the mode; in flight
    (surge left out too, the rest orthogonal) the same file passes."""
    def surge(d):
        d = dict(d)
        phi = d["phi"].copy()
        phi[:, 0, 5] += 0.3
        d["phi"] = phi
        return d

    ac = load_aircraft(_twin(folder, 30, data_edit=surge, name="surge"))
    build_structural_model(ac, "flight")
    with pytest.raises(AircraftModelError, match=r"mode 6 of the basis on the gear .* is not "
                                                 r"orthogonal to the rigid surge"):
        build_structural_model(ac, "ground")


def test_the_truncation_error_is_the_attach_grids_local_flexibility():
    """Why a truncated file converges slowly, and what it misses: on the beam
    builder's own flight (K, M), the synthesis from plunge, pitch and 30 modes
    (Ritz, B^T K B and B^T M B) gives the ground frequencies to 3.5e-4; with
    the two static attachment vectors added (inertia relief: a unit vertical
    load at each attach grid, off the rigid motions) to 3.5e-7 (the first ten
    3e-9).  The modal file has no place for such vectors (docs/user/nastran.md)."""
    import scipy.linalg as la
    from epw_mmae.structure.model import build_structure
    from epw_mmae.structure.modes import basic_forms, rigid_body_modes, support_dofs

    ac = example_aircraft()
    st, stg = build_structure(ac, "flight"), build_structure(ac, "ground")
    ref = build_structural_model(ac, "ground").forms.f_hz
    K, M = st.K, st.M
    R, names = rigid_body_modes(st)
    f = np.setdiff1d(np.arange(len(K)), support_dofs(st, names))
    where = {int(g): j for j, g in enumerate(st.full_index)}
    att = [where[6 * stg.gear_nodes[g.name][0] + 1] for g in ac.gear]
    MR = M @ R
    P = np.eye(len(K)) - R @ la.solve(R.T @ MR, MR.T)
    X = np.zeros((len(K), len(att)))
    for k, a in enumerate(att):
        F = P.T[:, a]                                   # the unit load, inertia relieved
        X[f, k] = la.solve(K[np.ix_(f, f)], F[f], assume_a="pos")
    X = P @ X
    phi = basic_forms(st, 30).phi
    err = {}
    for name, B in (("modes", phi), ("modes + attachment", np.column_stack([phi, X]))):
        nb, L = B.shape[1], len(ac.gear)
        Ks, Ms = np.zeros((nb + L, nb + L)), np.zeros((nb + L, nb + L))
        Ks[:nb, :nb], Ms[:nb, :nb] = B.T @ K @ B, B.T @ M @ B
        for k, g in enumerate(ac.gear):
            e = np.zeros(nb + L)
            e[:nb], e[nb + k] = B[att[k]], -1.0
            Ks += g.oleo_stiffness * np.outer(e, e)
            Ks[nb + k, nb + k] += g.tyre_stiffness
            Ms[nb + k, nb + k] = g.unsprung_mass
        fz = np.sqrt(la.eigh(0.5 * (Ks + Ks.T), 0.5 * (Ms + Ms.T), eigvals_only=True)[:30])
        err[name] = float(np.abs(fz / (2 * np.pi) / ref - 1.0).max())
    assert 1e-4 < err["modes"] < 1e-3, err
    assert err["modes + attachment"] < 1e-3 * err["modes"], err
