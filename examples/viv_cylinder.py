"""Vortex-induced vibration of a spring-mounted cylinder with one run_case call (edit CASE below).

A circular cylinder (D = 1) on a transverse spring at Re = 100, mass ratio
m* = 10, zero damping, reduced velocity UR, in a Mach 0.2 free stream: the flow
is converged with the cylinder fixed (steady iterations), then the cylinder is
released with a small transverse velocity, and the coupled loop (paper's weak
scheme, RK4) runs for DURATION convective times. The script prints the
amplitude ratio, the frequency ratio and the cost split, and plots y(t).

Run:  python examples/viv_cylinder.py      (a few minutes on 2 cores)
See benchmarks/viv_cylinder.py for the sweep over Ur with a developed-shedding start.
"""

import math

import numpy as np

from fsi_core.coupling import mass_from_mass_ratio, run_case

UR = 5.5  # reduced velocity U / (f_n D)
MASS_RATIO = 10.0  # m* (Eq. 22)
DURATION = 100.0  # convective times D / U after the release
DT = 0.2  # physical time step [D / U]

mass = mass_from_mass_ratio(MASS_RATIO, density=1.0, diameter=1.0, span=1.0)
CASE = {
    "flight": {"mach": 0.2, "nondimensional": True},  # rho = U = 1
    "mesh": {
        "preset": "viv-coarse",
        "builder": "cylinder_2d",
        "options": {
            "n_quarter": 12,
            "n_radial": 12,
            "first_cell": 0.02,
            "wake_size": 0.4,
            "far_size": 3.0,
            "domain": [-12.0, 25.0, -12.0, 12.0],
        },
    },
    "structure": {
        "builder": "rigid_section",
        "options": {
            "mass": mass,
            "dofs": ["transverse"],
            "frequencies_hz": [1.0 / UR],
            "damping_ratios": 0.0,
            "node_radius": 0.5,
        },
    },
    "solver": {
        "gas": {"viscosity": "constant", "reynolds": 100.0},
        "boundaries": {
            "cylinder": "wall",
            "inlet": "farfield",
            "outlet": "farfield",
            "sides": "farfield",
        },
        "time": {"preconditioning": True, "inner_iterations": 20},
    },
    "interface": {"monitor_point": [0.0, 0.0, 0.0]},
    "coupling": {"scheme": "weak", "predictor": "none", "integrator": "rk4"},
    "run": {
        "kind": "free_response",
        "dt": DT,
        "n_steps": int(DURATION / DT),
        "steady_iterations": 200,
        "qdot0": [0.05 * math.sqrt(mass)],  # y'(0) = 0.05 U
        "max_displacement": 3.0,
        "show_progress": True,
    },
    "analysis": {"t_start": 0.5 * DURATION},
}


def main():
    rec = run_case(CASE)
    h, s = rec.histories, rec.summary
    y = h["monitor_displacement"][:, 1]
    win = h["t"] >= CASE["analysis"]["t_start"]
    print(f"status: {rec.status} {rec.reason}")
    print(
        f"A/D = {np.abs(y[win] - y[win].mean()).max():.3f}, "
        f"f/f_n = {s['frequency_hz'][0] * UR:.3f} (window t >= {CASE['analysis']['t_start']:g})"
    )
    c = s["cost"]
    print(
        f"cost per step: CFD {c['median_s_per_step']['cfd']:.3f} s, coupling "
        f"{c['coupling_s_per_step'] * 1e3:.2f} ms "
        f"({100 * c['coupling_fraction_of_cfd']:.2f} % of CFD)"
    )
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3))
    ax.plot(h["t"], y)
    ax.set_xlabel("t U / D")
    ax.set_ylabel("y / D")
    ax.set_title(f"VIV at Ur = {UR:g}, m* = {MASS_RATIO:g}, Re = 100")
    fig.tight_layout()
    fig.savefig("viv_cylinder_example.png", dpi=120)
    print("wrote viv_cylinder_example.png")


if __name__ == "__main__":
    main()
