"""A single run keeps a partial record (histories so far) that can be read while it runs.

The coupled march (fsi_core.coupling.run) writes its histories every FSI_PARTIAL_EVERY
seconds; here the interval is 0 s (every step) and the file is read from inside the march,
after step 2 of 4, where it must hold exactly the first 2 steps and the status "running";
at the end it holds all steps and "completed", equal to the run record's histories.
"""

import copy

import numpy as np
import pytest

from fsi_core.coupling import mass_from_mass_ratio, rigid_section_model, run_coupled
from fsi_core.coupling.driver import CouplingDriver
from fsi_core.coupling.partial import PARTIAL_NAME, read_partial
from fsi_core.config import ConfigError

CYL_BC = {"cylinder": "wall", "inlet": "farfield", "outlet": "farfield", "sides": "farfield"}


@pytest.fixture(scope="module")
def cylinder_mesh():
    from fsi_core.mesh import gmsh_cases

    return gmsh_cases.cylinder_2d(
        n_quarter=6, n_radial=5, first_cell=0.05, wake_size=1.0, far_size=3.0,
        domain=(-6.0, 12.0, -6.0, 6.0),
    )


def _case(directory):
    return {
        "flight": {"mach": 0.2, "nondimensional": True},
        "solver": {
            "gas": {"viscosity": "constant", "reynolds": 50.0},
            "boundaries": CYL_BC,
            "time": {"inner_iterations": 6, "min_inner_iterations": 2},
        },
        "run": {"kind": "free_response", "dt": 0.2, "n_steps": 4, "qdot0": [0.1],
                "directory": str(directory)},
    }


def test_partial_record_is_readable_during_the_run_and_complete_after(
    cylinder_mesh, tmp_path, monkeypatch
):
    monkeypatch.setenv("FSI_PARTIAL_EVERY", "0.000001")  # write after every step
    path = tmp_path / PARTIAL_NAME
    seen = {}
    real_step = CouplingDriver.step

    def step_and_peek(self):
        if self.n == 2:  # the file as written after step 2, read before step 3
            seen["before3"] = read_partial(path)
        return real_step(self)

    monkeypatch.setattr(CouplingDriver, "step", step_and_peek)
    m = mass_from_mass_ratio(10.0, 1.0, 1.0, 1.0)
    model = rigid_section_model(mass=m, dofs=("y",), frequencies_hz=0.2, node_radius=0.5)
    rec = run_coupled(copy.deepcopy(cylinder_mesh), model, _case(tmp_path))
    assert rec.status == "completed"
    mid = seen["before3"]
    assert mid["status"] == "running" and mid["step"] == 2 and mid["total"] == 4
    assert mid["histories"]["t"].shape[0] == 3  # t_0 .. t_2
    end = read_partial(path)
    assert end["status"] == "completed" and end["step"] == 4
    for k in ("t", "q"):
        np.testing.assert_array_equal(end["histories"][k], rec.histories[k])


def test_read_partial_refuses_a_missing_or_foreign_file(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        read_partial(tmp_path / "none.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ConfigError, match="not a partial record"):
        read_partial(tmp_path / "other.npz")


def test_partial_record_key_names_the_mesh_and_the_model():
    """Two runs with one case config but another mesh (a grid study run beside its coarse run)
    or another modal model must not write one cache file."""
    from fsi_core.coupling.run import _partial_key

    m = mass_from_mass_ratio(10.0, 1.0, 1.0, 1.0)
    a = rigid_section_model(mass=m, dofs=("y",), frequencies_hz=0.2, node_radius=0.5)
    b = rigid_section_model(mass=m, dofs=("y",), frequencies_hz=0.3, node_radius=0.5)
    cfg = {"run": {"kind": "free_response", "dt": 0.2}}
    k = _partial_key(cfg, "mesh-1", a)
    assert k == _partial_key(copy.deepcopy(cfg), "mesh-1", a)
    assert k != _partial_key(cfg, "mesh-2", a)
    assert k != _partial_key(cfg, "mesh-1", b)
