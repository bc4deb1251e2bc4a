

def test_the_modal_file_reads_with_numpy_alone(tmp_path):
    """The neutral file the deck's modes come in: written from any model
    and modes with the attributes named, read and validated with numpy only
    (the main environment; phase B reads it there)."""
    from types import SimpleNamespace

    import numpy as np

    from epw_mmae.datafile import InputError
    from epw_mmae.nastran.modal_file import read_modal_file, write_modal_file

    g, n = 3, 2
    red = SimpleNamespace(wtmass=1.0, grid_ids=np.array([1, 5, 9]), xyz=np.zeros((g, 3)),
                          cd_frames=np.tile(np.eye(3), (g, 1, 1)), not_used=["AERO"])
    modes = SimpleNamespace(f_hz=np.array([0.0, 2.5]), rigid=np.array([True, False]),
                            gen_mass=np.array([10.0, 3.0]), gen_stiffness=np.array([0.0, 7.4]),
                            phi_basic=np.ones((g, 6, n)))
    p = write_modal_file(tmp_path / "m.npz", red, modes, units="SI", source="x.bdf")
    d = read_modal_file(p)
    assert list(d["grid_id"]) == [1, 5, 9] and str(d["units"]) == "SI"
    with pytest.raises(ValueError, match="units"):
        write_modal_file(tmp_path / "u.npz", red, modes, units="imperial")
    modes.f_hz = np.array([2.5, 0.0])
    with pytest.raises(InputError, match="f_hz"):
        write_modal_file(tmp_path / "b.npz", red, modes, units="SI")
