"""Checkpoints restart a run to the bit-identical result; divergence ends as a classified error."""

from dataclasses import replace

import numpy as np
import pytest

from fsi_core.cfd import (
    DivergenceError,
    FlowSolver,
    FreeStreamSettings,
    NumericsSettings,
    OutputSettings,
    SolverSettings,
    TimeSettings,
)
from fsi_core.config import ConfigError
from fsi_core.mesh import box, channel, rectangle


def _mesh():
    return rectangle(
        8,
        6,
        cell="tri",
        perturb=0.2,
        seed=7,
        names={"xmin": "far", "xmax": "far", "ymin": "wall", "ymax": "far"},
    )


def _settings(**kw):
    return SolverSettings(
        freestream=FreeStreamSettings(mach=0.4, alpha_deg=5.0, nondimensional=True),
        time=TimeSettings(mode="unsteady", dt=0.1, inner_iterations=6),
        boundaries={"far": "farfield", "wall": "slip_wall"},
        **kw,
    )


def _nodes(mesh, t):
    """Prescribed wall-following motion: interior and wall nodes move in x-y."""
    x0 = mesh.nodes_ref
    x = x0.copy()
    x[:, 1] += 0.02 * np.sin(3.0 * t) * np.exp(-x0[:, 1]) * np.sin(np.pi * x0[:, 0])
    return x


def _run(sol, mesh, steps):
    for _ in range(steps):
        sol.step(nodes_next=_nodes(mesh, sol.time + sol.settings.time.dt))


def test_unsteady_moving_restart_is_bit_identical(tmp_path):
    # the reference run writes no checkpoint: the restarted run continues exactly as the
    # uninterrupted one (the Newton-Krylov preconditioner is part of the checkpoint)
    mesh_a = _mesh()
    a = FlowSolver(mesh_a, _settings())
    _run(a, mesh_a, 6)
    loads_a = a.wall_loads(["wall"]).traction

    mesh_b = _mesh()
    b = FlowSolver(mesh_b, _settings())
    _run(b, mesh_b, 3)
    loads_b = b.wall_loads(["wall"]).traction.copy()
    path = b.save_checkpoint(tmp_path / "ck.npz")
    del b
    mesh_c = _mesh()
    c = FlowSolver(mesh_c, _settings())
    c.load_checkpoint(path)
    assert c.step_count == 3
    # the loads at the restart time are those of the original run (the coupling loop
    # computes the generalized forces from them before the next step)
    assert np.array_equal(c.wall_loads(["wall"]).traction, loads_b)
    _run(c, mesh_c, 3)
    assert c.time == a.time and c.step_count == a.step_count
    assert np.array_equal(c.u, a.u)  # bit-identical, not just close
    assert np.array_equal(mesh_c.nodes, mesh_a.nodes)
    assert np.array_equal(c.wall_loads(["wall"]).traction, loads_a)
    assert c.history["inner_iterations"] == a.history["inner_iterations"]
    assert not np.array_equal(a.u, FlowSolver(_mesh(), _settings()).u)  # the flow did evolve


@pytest.mark.parametrize(
    "inner, operator",
    [("lusgs", "matrix_free"), ("newton_krylov", "matrix_free"), ("newton_krylov", "first_order")],
)
def test_checkpoints_do_not_change_the_run_and_resume_it_bit_identically(
    tmp_path, inner, operator
):
    def settings():
        s = _settings()
        newton = replace(s.time.newton, operator=operator)
        return replace(s, time=replace(s.time, inner_solver=inner, newton=newton))

    mesh_a = _mesh()
    a = FlowSolver(mesh_a, settings())  # no checkpoint
    _run(a, mesh_a, 7)

    mesh_b = _mesh()
    b = FlowSolver(mesh_b, settings())
    paths = []
    for _ in range(7):
        _run(b, mesh_b, 1)
        paths.append(b.save_checkpoint(tmp_path / f"b{b.step_count}.npz"))  # every step
    # writing the checkpoints did not change the run
    assert np.array_equal(b.u, a.u) and np.array_equal(mesh_b.nodes, mesh_a.nodes)
    assert b.history["inner_iterations"] == a.history["inner_iterations"]
    if inner == "newton_krylov":
        # the preconditioner is reused across steps here (what a checkpoint must carry)
        assert b._nk.valid and b._nk.builds < b.step_count

    for k in (1, 3):
        mesh_c = _mesh()
        c = FlowSolver(mesh_c, settings())
        c.load_checkpoint(paths[k - 1])
        if inner == "newton_krylov":
            # right after the load: the Newton-Krylov state the writer had then
            ck = FlowSolver(_mesh(), settings())
            _run(ck, ck.mesh, k)
            for f in ("valid", "built_key", "age", "force_refresh"):
                assert getattr(c._nk, f) == getattr(ck._nk, f), f
            assert np.array_equal(c._nk.factors, ck._nk.factors)
            assert np.array_equal(c._nk.jac.blocks, ck._nk.jac.blocks)
            assert np.array_equal(c._nk.rowscale, ck._nk.rowscale)
        _run(c, mesh_c, 7 - k)
        assert c.step_count == a.step_count and c.time == a.time
        assert np.array_equal(c.u, a.u), k  # bit-identical, not just close
        assert c.history["inner_iterations"] == a.history["inner_iterations"]
        assert c.newton_stats == a.newton_stats


def test_a_checkpoint_with_other_newton_settings_rebuilds_the_preconditioner(tmp_path):
    mesh = _mesh()
    a = FlowSolver(mesh, _settings())
    _run(a, mesh, 2)
    assert a._nk.valid
    path = a.save_checkpoint(tmp_path / "a.npz")
    s = _settings()
    other = "float64" if a._nk.factors.dtype == np.float32 else "float32"
    s = replace(s, time=replace(s.time, newton=replace(s.time.newton, precision=other)))
    c = FlowSolver(_mesh(), s)
    c.load_checkpoint(path, strict=False)  # factors of another precision: not used
    assert c._nk is None or not c._nk.valid
    _run(c, c.mesh, 1)
    assert c._nk.valid and c.step_count == 3


def test_snapshot_restore_redoes_a_step_bit_identically():
    # a strongly coupled sub-iteration: take the start-of-step state, try another motion,
    # go back and take the original one; the run is the one that never tried
    mesh_a = _mesh()
    a = FlowSolver(mesh_a, _settings())
    _run(a, mesh_a, 4)

    mesh_b = _mesh()
    b = FlowSolver(mesh_b, _settings())
    _run(b, mesh_b, 2)
    snap = b.snapshot()
    t_next = b.time + b.settings.time.dt
    b.step(nodes_next=2.0 * _nodes(mesh_b, t_next) - mesh_b.nodes_ref)  # a different trial motion
    assert b.step_count == 3 and not np.array_equal(mesh_b.nodes, _nodes(mesh_b, t_next))
    b.restore(snap)
    assert b.step_count == 2 and len(b.history["inner_iterations"]) == 2
    _run(b, mesh_b, 2)
    assert b.time == a.time and np.array_equal(b.u, a.u)
    assert np.array_equal(mesh_b.nodes, mesh_a.nodes)
    assert np.array_equal(b.wall_loads(["wall"]).traction, a.wall_loads(["wall"]).traction)
    # a snapshot belongs to a mesh of its shape
    other = FlowSolver(
        rectangle(5, 4, names={"xmin": "far", "xmax": "far", "ymin": "wall", "ymax": "far"}),
        _settings(),
    )
    with pytest.raises(ConfigError, match="snapshot 'u' has shape"):
        other.restore(snap)


def test_steady_restart_is_bit_identical(tmp_path):
    s = SolverSettings(
        freestream=FreeStreamSettings(mach=0.5, nondimensional=True),
        time=TimeSettings(cfl=2.0, cfl_max=50.0, cfl_ramp_iterations=10),
        boundaries={"far": "farfield", "wall": "slip_wall"},
    )
    m1 = _mesh()
    m1.update_geometry(_nodes(m1, 0.5))  # a bump on the wall
    a = FlowSolver(m1, s)
    a.solve_steady(8, tolerance_orders=12)
    a.solve_steady(12, tolerance_orders=12)
    m2 = _mesh()
    m2.update_geometry(_nodes(m2, 0.5))
    b = FlowSolver(m2, s)
    b.solve_steady(8, tolerance_orders=12)
    b.save_checkpoint(tmp_path / "s.npz")
    m3 = _mesh()
    c = FlowSolver(m3, s)
    c.load_checkpoint(tmp_path / "s.npz")
    c.solve_steady(12, tolerance_orders=12)
    assert np.array_equal(c.u, a.u)
    assert c.history["residual"] == a.history["residual"]


def test_checkpoint_refuses_other_mesh_or_settings(tmp_path):
    m = _mesh()
    a = FlowSolver(m, _settings())
    p = a.save_checkpoint(tmp_path / "a.npz")
    with pytest.raises(ConfigError, match="mesh hash"):
        FlowSolver(
            rectangle(
                9,
                6,
                cell="tri",
                names={"xmin": "far", "xmax": "far", "ymin": "wall", "ymax": "far"},
            ),
            _settings(),
        ).load_checkpoint(p)
    other = SolverSettings(
        freestream=FreeStreamSettings(mach=0.5, nondimensional=True),
        time=TimeSettings(mode="unsteady", dt=0.1),
        boundaries={"far": "farfield", "wall": "slip_wall"},
    )
    with pytest.raises(ConfigError, match="different settings"):
        FlowSolver(_mesh(), other).load_checkpoint(p)
    with pytest.raises(ConfigError, match="does not exist"):
        a.load_checkpoint(tmp_path / "missing.npz")


def test_divergence_stops_with_classified_error_and_saved_state(tmp_path):
    """Explicit RK3 far above its stability limit blows up; the run ends with a
    DivergenceError naming step and cell, and the last good state is saved."""
    mesh = channel(40)
    s = SolverSettings(
        freestream=FreeStreamSettings(mach=0.5, nondimensional=True),
        numerics=NumericsSettings(limiter="none"),
        time=TimeSettings(mode="unsteady", scheme="rk3", dt=1.0, cfl=20.0),
        boundaries={"left": "slip_wall", "right": "slip_wall", "wall": "slip_wall"},
        output=OutputSettings(directory=str(tmp_path)),
    )
    sol = FlowSolver(mesh, s)
    x = mesh.cell_centroid[:, 0]
    sol.set_primitive(np.where(x[:, None] < 0.5, [1.0, 0, 0, 0, 1.0], [0.125, 0, 0, 0, 0.1]))
    with pytest.raises(DivergenceError) as info:
        for _ in range(200):
            sol.step()
    err = info.value
    assert err.reason in ("nan", "negative_density", "negative_pressure")
    assert 0 <= err.cell < mesh.n_cells and err.step >= 0
    assert f"cell {err.cell}" in str(err)
    assert err.checkpoint is not None
    good = np.load(err.checkpoint)["u"]
    assert np.all(np.isfinite(good)) and good[:, 0].min() > 0
    assert good[0, 0] == 1.0 and good[-1, 0] == 0.125  # the state at the start of the step


def test_inverted_mesh_motion_is_refused(tmp_path):
    mesh = box(3, 3, 3, cell="tet")
    s = SolverSettings(
        freestream=FreeStreamSettings(mach=0.5, nondimensional=True),
        time=TimeSettings(mode="unsteady", dt=0.1),
        boundaries={p.name: "farfield" for p in mesh.patches},
        output=OutputSettings(directory=str(tmp_path)),
    )
    sol = FlowSolver(mesh, s)
    x = mesh.nodes.copy()
    inner = np.setdiff1d(np.arange(mesh.n_nodes), mesh.boundary_nodes())
    x[inner[0]] += [2.0, 0.0, 0.0]  # pushes a node through its neighbours
    with pytest.raises(DivergenceError) as info:
        sol.step(nodes_next=x)
    assert info.value.reason == "inverted_cells"
    assert np.array_equal(np.load(info.value.checkpoint)["nodes"], mesh.nodes_ref)


def test_results_do_not_depend_on_the_thread_count():
    """Fixed SGS blocks and serial reductions: 1 and 2 threads give identical states."""
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs 2 numba threads")
    out = []
    for th in (1, 2):
        mesh = _mesh()
        sol = FlowSolver(mesh, _settings(threads=th))
        _run(sol, mesh, 3)
        out.append(sol.u.copy())
    assert np.array_equal(out[0], out[1])
