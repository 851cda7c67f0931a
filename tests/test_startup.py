"""A command starts without the libraries it does not use: building the parser (every
command's options) and a synth run import neither trimesh, scipy nor h5py (bench/startup.py
measures what that saves)."""

import pytest

from conftest import load_bench


@pytest.mark.slow
def test_a_synth_run_imports_no_mesh_library_scipy_or_h5py(tmp_path):
    startup = load_bench("startup")
    argv = ["synth", "--n", "1", "--size", "64x48", "--out", str(tmp_path / "s"), "--workers", "0", "--quiet"]
    assert startup.libraries_at_start(argv) == []
    assert (tmp_path / "s" / "manifest.json").is_file()
