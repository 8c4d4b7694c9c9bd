"""The coupling loop with the real flow solver on small 2-D meshes.

GCL through the loop, virtual-work consistency of the transfer pair, an
in-vacuo spring-mounted body against its closed form, classified ends
(mesh inversion, amplitude limit, flow blow-up, failure), restart continuity,
forced motion, energy balance weak vs strong, configuration handling.
"""

import copy
import json
import math

import numpy as np
import pytest

from fsi_core.cfd import DivergenceError, FlowSolver
from fsi_core.config import ConfigError
from fsi_core.coupling import (
    CaseConfig,
    CoupledSimulation,
    FluidStructureInterface,
    RunRecord,
    load_case,
    mass_from_mass_ratio,
    resolve_config,
    rigid_mode_field,
    rigid_section_model,
    run_case,
    run_coupled,
)
from fsi_core.deform import deformers
from fsi_core.mesh import rectangle
from fsi_core.structure.modal import ModalModel

CYL_BC = {"cylinder": "wall", "inlet": "farfield", "outlet": "farfield", "sides": "farfield"}


@pytest.fixture(scope="module")
def cylinder_mesh():
    from fsi_core.mesh import gmsh_cases

    return gmsh_cases.cylinder_2d(
        n_quarter=6,
        n_radial=5,
        first_cell=0.05,
        wake_size=1.0,
        far_size=3.0,
        domain=(-6.0, 12.0, -6.0, 6.0),
    )


@pytest.fixture
def cyl(cylinder_mesh):
    """A fresh copy per test (a run moves the mesh nodes)."""
    return copy.deepcopy(cylinder_mesh)


def _cyl_case(**run):
    base = {
        "flight": {"mach": 0.2, "nondimensional": True},
        "solver": {
            "gas": {"viscosity": "constant", "reynolds": 50.0},
            "boundaries": CYL_BC,
            "time": {"inner_iterations": 6, "min_inner_iterations": 2, "preconditioning": True},
        },
        "run": {"kind": "free_response", "dt": 0.2, "n_steps": 4},
    }
    base["run"].update(run)
    return base


def _viv_model(ur=5.0, dofs=("y",)):
    m = mass_from_mass_ratio(10.0, 1.0, 1.0, 1.0)
    return rigid_section_model(mass=m, dofs=dofs, frequencies_hz=1.0 / ur, node_radius=0.5)


# ---------------------------------------------------------------------------
# geometric conservation through the loop
# ---------------------------------------------------------------------------


def test_uniform_flow_is_preserved_on_an_arbitrarily_moving_mesh():
    """Forced random motion of arbitrary (random TPS) modes: the free stream stays uniform."""
    mesh = rectangle(10, 8, lengths=(3.0, 2.0), cell="tri", perturb=0.2, seed=1)
    rng = np.random.default_rng(0)
    nodes = np.c_[rng.uniform(-0.5, 3.5, 12), rng.uniform(-0.5, 2.5, 12), np.zeros(12)]
    shapes = np.zeros((2, 12, 3))
    shapes[:, :, :2] = rng.standard_normal((2, 12, 2))
    model = ModalModel(
        node_coords=nodes, frequencies_hz=[1.0, 2.0], damping_ratios=0.0, mode_shapes=shapes
    )
    sides = ["xmin", "xmax", "ymin", "ymax"]
    cfg = load_case(
        {
            "flight": {"mach": 0.5, "nondimensional": True, "alpha_deg": 30.0},
            "solver": {
                "boundaries": {s: "farfield" for s in sides},
                "time": {"inner_iterations": 4, "min_inner_iterations": 4},
            },
            "interface": {"moving_patches": sides},
            "run": {
                "kind": "forced_motion",
                "dt": 0.05,
                "n_steps": 10,
                "excitation": {
                    "signal": "random",
                    "displacement": 0.06,
                    "band_hz": [0.5, 4.0],
                    "ramp_fraction": 0.0,
                },
            },
        }
    )
    sim = CoupledSimulation(mesh, model, cfg)
    sim.prepare()
    sim.release()
    sim.march()
    winf = sim.solver.freestream.primitive()
    dev = np.abs(sim.solver.primitive() - winf).max() / np.abs(winf).max()
    # discrete GCL: only round-off of O(1e3) flux evaluations per cell
    assert dev < 1e-13
    # the mesh really moved, exactly as x0 + sum q_i D_i with the wall nodes on phi q
    q = sim.driver.q
    moved = np.abs(mesh.nodes - mesh.nodes_ref).max()
    assert moved > 0.01
    surf = sim.deformer.surface_nodes
    np.testing.assert_allclose(
        mesh.nodes[surf] - mesh.nodes_ref[surf], sim.interface.surface_displacement(q), atol=1e-14
    )


# ---------------------------------------------------------------------------
# transfer pair
# ---------------------------------------------------------------------------


def test_virtual_work_of_the_transfer_pair_is_consistent(cyl):
    """Fluid-side work = structure-side work (H^T transfer) = q . F (Eq. 9), for elastic shapes."""
    rng = np.random.default_rng(3)
    ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    nodes = np.concatenate(
        [np.c_[r * np.cos(ang + r), r * np.sin(ang + r), np.zeros(24)] for r in (0.5, 0.8)]
    )
    shapes = rng.standard_normal((3, nodes.shape[0], 3))
    model = ModalModel(
        node_coords=nodes, frequencies_hz=[1.0, 2.0, 3.0], damping_ratios=0.0, mode_shapes=shapes
    )
    itf = FluidStructureInterface(cyl, model, ["cylinder"], np.zeros(0, np.int64))
    f = rng.standard_normal((itf.faces.size, 3))
    q = rng.standard_normal(3)
    vw = itf.virtual_work_check(f, q)
    assert vw["relative_difference"] < 1e-12  # round-off of the factorised TPS solve
    # Eq. 9 with the interpolated shapes == projection of the transferred nodal forces
    gaf = itf.generalized_force(f / cyl.face_area[itf.faces][:, None], cyl.face_area[itf.faces])
    fs = itf.nodal_forces(f)
    np.testing.assert_allclose(gaf, np.einsum("mnk,nk->m", shapes, fs), rtol=1e-11)


# ---------------------------------------------------------------------------
# spring-mounted body in vacuo: the loop reproduces the exact structural solution
# ---------------------------------------------------------------------------


def test_spring_mounted_body_without_fluid_load_is_exact(cyl):
    m = 3.0
    model = rigid_section_model(
        mass=m,
        dofs=("x", "y", "pitch"),
        frequencies_hz=(0.3, 0.2, 0.5),
        damping_ratios=(0.02, 0.0, 0.05),
        inertia=0.4,
        node_radius=0.5,
    )
    q0 = np.array([0.0, 0.05, 0.0]) * math.sqrt(m)
    v0 = np.array([0.03, 0.0, 0.02]) * math.sqrt(m)
    case = _cyl_case(n_steps=12, q0=list(q0), qdot0=list(v0), ramp_steps=3)
    case["interface"] = {"load_patches": [], "moving_patches": ["cylinder"]}
    case["coupling"] = {"integrator": "exact"}
    sim = CoupledSimulation(cyl, model, load_case(case))
    sim.prepare()
    sim.release()
    sim.march()
    h = sim.driver.histories()
    t = h["t"]
    w = 2 * np.pi * model.frequencies_hz
    z = model.damping_ratios
    wd = w * np.sqrt(1 - z**2)
    e = np.exp(-np.outer(t, z * w))
    exact = e * (q0 * np.cos(np.outer(t, wd)) + (v0 + z * w * q0) / wd * np.sin(np.outer(t, wd)))
    # exact discrete-time integrator: round-off only
    np.testing.assert_allclose(h["q"], exact, rtol=0, atol=1e-12 * np.abs(q0 + v0).max())
    np.testing.assert_array_equal(h["gaf"], 0.0)
    # the wall follows the rigid motion u = t + theta x r (small rotation, linearised)
    wall = sim.deformer.surface_nodes
    amp = model.metadata["modal_matrix"] @ h["q"][-1]  # DOF amplitudes (x, y, theta)
    u = np.tensordot(amp, rigid_mode_field(cyl.nodes_ref[wall], ("x", "y", "rz")), axes=(0, 0))
    np.testing.assert_allclose(cyl.nodes[wall] - cyl.nodes_ref[wall], u, atol=1e-13)
    np.testing.assert_allclose(
        h["monitor_displacement"][-1], sim.interface.monitor_displacement(h["q"][-1]), atol=1e-15
    )


# ---------------------------------------------------------------------------
# classified ends
# ---------------------------------------------------------------------------


def test_mesh_inversion_ends_as_a_classified_result(cyl, tmp_path):
    """Forced transverse motion of 5 D in a +-6 D box: cells invert; status, reason, state."""
    case = _cyl_case(
        kind="forced_motion",
        n_steps=12,
        dt=0.25,
        directory=str(tmp_path),
        excitation={
            "signal": "harmonic",
            "frequency_hz": 0.1,
            "displacement": 5.0,
            "ramp_fraction": 0.0,
        },
    )
    rec = run_coupled(cyl, _viv_model(), case)
    assert rec.status == "mesh_inverted"
    assert rec.is_divergent_result
    assert "at step" in rec.reason and "cell" in rec.reason and "amplitude" in rec.reason
    n = rec.summary["n_steps_done"]
    assert 0 < n < 12
    assert rec.histories["t"].shape[0] == n + 1
    for k, v in rec.histories.items():
        assert np.all(np.isfinite(v)), k
    assert rec.summary["stop"] == "mesh_inverted"
    assert len(rec.summary["inverted_cells"]) > 0
    saved = rec.summary["saved_state"]
    assert (tmp_path / "diverged_state.npz").exists() and saved.endswith("diverged_state.npz")


def test_a_release_that_alone_reaches_the_amplitude_limit_is_no_verdict(cyl):
    """Released at 0.2 m/s, the 0.2 Hz section swings 0.2 / omega = 0.16 m undamped: a
    limit of 0.05 m is reached by the release itself, which says nothing about growth."""
    model = _viv_model()
    v0 = 0.2 * math.sqrt(mass_from_mass_ratio(10.0, 1.0, 1.0, 1.0))
    rec = run_coupled(cyl, model, _cyl_case(n_steps=10, qdot0=[v0], max_displacement=0.05))
    assert rec.status == "failed"
    assert rec.summary["stop"] == "release_reaches_limit"
    assert rec.summary["release_envelope"] == pytest.approx(0.2 / (2 * math.pi * 0.2), rel=1e-6)
    assert "max_displacement" in rec.reason and "release" in rec.reason
    assert "diverging" not in rec.reason
    assert np.abs(rec.histories["monitor_displacement"]).max() <= 0.05


def test_flow_blowup_and_other_errors_are_classified(cyl, monkeypatch):
    calls = {"n": 0}
    orig = FlowSolver.step

    def failing(self, dt=None, nodes_next=None):
        calls["n"] += 1
        if calls["n"] == 3:
            raise DivergenceError(
                "flow solution diverged (nan) in cell 7", step=3, iteration=2, cell=7, reason="nan"
            )
        return orig(self, dt, nodes_next)

    monkeypatch.setattr(FlowSolver, "step", failing)
    rec = run_coupled(copy.deepcopy(cyl), _viv_model(), _cyl_case(qdot0=[0.1]))
    assert rec.status == "numerical_failure" and "cell 7" in rec.reason
    assert not rec.is_divergent_result and rec.summary["stop"] == "flow_diverged"
    assert rec.summary["n_steps_done"] == 2
    calls["n"] = 0

    def broken(self, dt=None, nodes_next=None):
        calls["n"] += 1
        if calls["n"] == 2:
            raise RuntimeError("disk full")
        return orig(self, dt, nodes_next)

    monkeypatch.setattr(FlowSolver, "step", broken)
    rec = run_coupled(cyl, _viv_model(), _cyl_case(qdot0=[0.1]))
    assert rec.status == "failed" and "disk full" in rec.reason
    assert "RuntimeError" in rec.summary["traceback"]


# ---------------------------------------------------------------------------
# restart
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "coupling",
    [
        {"scheme": "weak", "predictor": "force_linear"},
        {"scheme": "strong", "accelerator": "iqn_ils", "tolerance": 1e-6},
    ],
)
def test_restart_from_a_checkpoint_continues_the_same_run(cylinder_mesh, tmp_path, coupling):
    model = _viv_model()
    case = _cyl_case(n_steps=6, qdot0=[0.2], checkpoint_every=3, directory=str(tmp_path))
    case["coupling"] = coupling
    straight = run_coupled(copy.deepcopy(cylinder_mesh), model, case)
    assert straight.status == "completed"
    assert (tmp_path / "coupled_checkpoint.npz").exists()  # written at step 3
    resumed = run_coupled(copy.deepcopy(cylinder_mesh), model, case)  # resumes from step 3
    assert resumed.summary["resumed_from_step"] == 3
    for k, v in straight.histories.items():
        if not k.startswith("cost_"):  # wall-clock timings differ; the physics is bitwise equal
            np.testing.assert_array_equal(resumed.histories[k], v, err_msg=k)
    # a checkpoint of another case is refused
    other = copy.deepcopy(case)
    other["run"]["qdot0"] = [0.3]
    with pytest.raises(ConfigError, match="different case"):
        run_coupled(copy.deepcopy(cylinder_mesh), model, other)


# ---------------------------------------------------------------------------
# forced motion, energy, record contents
# ---------------------------------------------------------------------------


def test_forced_motion_record_has_what_the_rom_needs(cyl):
    model = _viv_model(dofs=("x", "y"))
    case = _cyl_case(
        kind="forced_motion",
        n_steps=6,
        excitation={"signal": "chirp", "displacement": 0.02, "band_hz": [0.1, 0.4], "seed": 2},
    )
    rec = run_coupled(cyl, model, case)
    assert rec.status == "completed" and rec.kind == "forced_motion"
    h = rec.histories
    for k in ("t", "q", "qdot", "gaf", "monitor_displacement", "force", "moment"):
        assert h[k].shape[0] == 7 and np.all(np.isfinite(h[k])), k
    from fsi_core.coupling.signals import excitation

    x, _ = excitation("chirp", h["t"], 2, band_hz=(0.1, 0.4), seed=2)
    scale = np.asarray(rec.summary["mode_scale"])
    np.testing.assert_allclose(h["q"], x * 0.02 / scale, rtol=1e-13)
    for k in ("q_dyn", "velocity", "density", "pressure", "temperature", "mach", "length", "area"):
        assert k in rec.summary["reference"]
    assert rec.summary["reference"]["mach"] == pytest.approx(0.2, rel=1e-12)
    json.dumps(rec.summary)  # JSON-safe
    # the fluid does work on a moving cylinder, and Eq. 9 is the force on a translation mode
    np.testing.assert_allclose(
        h["gaf"][:, 1],
        h["force"][:, 1] * scale[1],
        rtol=1e-10,
        atol=1e-12 * np.abs(h["gaf"][:, 1]).max(),
    )


def test_energy_balance_weak_versus_strong_with_cfd(cylinder_mesh):
    """On the flow solver the strong scheme's interface energy error is far below the weak one's."""
    model = _viv_model()
    v0 = 0.2 * math.sqrt(mass_from_mass_ratio(10.0, 1.0, 1.0, 1.0))
    err = {}
    for name, c in (
        ("weak", {"scheme": "weak"}),
        (
            "strong",
            {
                "scheme": "strong",
                "accelerator": "iqn_ils",
                "tolerance": 1e-7,
                "max_subiterations": 15,
            },
        ),
    ):
        case = _cyl_case(n_steps=8, qdot0=[v0])
        case["coupling"] = c
        rec = run_coupled(copy.deepcopy(cylinder_mesh), model, case)
        assert rec.status == "completed"
        err[name] = rec.summary["energy"]["relative_interface_error"]
        if name == "strong":
            assert rec.summary["coupling"]["unconverged_steps"] == 0
    assert err["strong"] < 1e-4  # tolerance 1e-7 of the force, 8 steps
    assert err["strong"] < 0.01 * err["weak"]


# ---------------------------------------------------------------------------
# configuration
# ---------------------------------------------------------------------------


def test_case_config_validation_and_resolution(tmp_path):
    case = _cyl_case(qdot0=[0.1])
    case["structure"] = {
        "builder": "rigid_section",
        "options": {"mass": 1.0, "frequencies_hz": 0.2},
    }
    res = resolve_config(case)
    assert res["solver"]["time"]["dt"] == 0.2 and res["solver"]["time"]["mode"] == "unsteady"
    assert resolve_config(res) == res  # idempotent (the data layer hashes it)
    assert run_case.resolve_config is resolve_config
    bad = copy.deepcopy(case)
    bad["run"]["dt"] = -1.0
    with pytest.raises(ConfigError, match="dt = -1.0"):
        load_case(bad)
    bad = copy.deepcopy(case)
    bad["coupling"] = {"schme": "weak"}
    with pytest.raises(ConfigError, match="unknown key 'schme'"):
        load_case(bad)
    bad = copy.deepcopy(case)
    bad["solver"]["boundaries"]["cylinder"] = "glue"
    with pytest.raises(ConfigError, match="glue"):
        load_case(bad)
    bad = copy.deepcopy(case)
    bad["flight"] = {"mach": 0.5}
    with pytest.raises(ConfigError, match="q_dyn"):
        load_case(bad)
    toml = tmp_path / "case.toml"
    toml.write_text(
        "[flight]\nmach = 0.2\nnondimensional = true\n"
        '[solver.boundaries]\nxmin = "farfield"\nxmax = "farfield"\n'
        'ymin = "farfield"\nymax = "farfield"\n'
        '[run]\nkind = "rigid"\ndt = 0.1\nn_steps = 2\n'
    )
    cfg = CaseConfig.from_toml(toml)
    assert cfg.run.kind == "rigid" and cfg.flight.mach == 0.2


def test_run_case_builds_mesh_and_model_from_the_config():
    """Builders by registry name and by dotted path; a rigid (frozen structure) run."""
    case = {
        "flight": {"mach": 0.3, "nondimensional": True},
        "mesh": {"preset": "box", "builder": "rectangle", "options": {"nx": 4, "ny": 3}},
        "structure": {
            "builder": "fsi_core.coupling.rigid:rigid_section_model",
            "options": {"mass": 2.0, "frequencies_hz": [1.0]},
        },
        "solver": {
            "boundaries": {s: "farfield" for s in ("xmin", "xmax", "ymin", "ymax")},
            "time": {"inner_iterations": 3},
        },
        "run": {"kind": "rigid", "dt": 0.1, "n_steps": 2},
    }
    rec = run_case(case)
    assert isinstance(rec, RunRecord) and rec.status == "completed" and rec.kind == "rigid"
    assert rec.histories["t"].tolist() == pytest.approx([0.0, 0.1, 0.2])
    assert rec.config["mesh"]["preset"] == "box" and len(rec.mesh_hash) == 64
    assert rec.summary["n_cells"] == 12
    with pytest.raises(ConfigError, match="not registered and not a dotted path"):
        run_case({**case, "mesh": {"builder": "no_such_mesh"}})


@pytest.mark.parametrize("method", deformers.names())
def test_incremental_mesh_deformation_matches_modal_at_small_amplitude(cylinder_mesh, method):
    """The re-linearised (incremental) option of each deformation method runs through the loop,
    also strongly coupled, and agrees with the modal precomputation where the motion is small."""
    model = _viv_model()
    v0 = 0.05 * math.sqrt(mass_from_mass_ratio(10.0, 1.0, 1.0, 1.0))
    out = {}
    for mode in ("modal", "incremental"):
        case = _cyl_case(n_steps=4, qdot0=[v0])
        case["interface"] = {"deformation": method, method: {"mode": mode}}
        case["coupling"] = {"scheme": "strong", "accelerator": "aitken", "tolerance": 1e-6}
        rec = run_coupled(copy.deepcopy(cylinder_mesh), model, case)
        assert rec.status == "completed"
        out[mode] = rec.histories
    # y ~ 0.01 D: the springs (or the RBF centres) change by O(1e-2) between the two linearisations,
    # the interior node positions by O(1e-4) D, the loads by far less than their own size
    np.testing.assert_allclose(
        out["incremental"]["q"],
        out["modal"]["q"],
        rtol=1e-3,
        atol=1e-6 * np.abs(out["modal"]["q"]).max(),
    )
    np.testing.assert_allclose(
        out["incremental"]["gaf"],
        out["modal"]["gaf"],
        rtol=0,
        atol=1e-2 * np.abs(out["modal"]["gaf"]).max(),
    )
