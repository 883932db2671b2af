"""Regenerate the example data sets of ``smcsim fit`` from smcsim's forward models.

    python examples/characterization/make_examples.py

writes ``heat.csv``, ``viscosity.csv``, ``compaction.csv``, ``friction.csv`` and
``patch.csv`` next to this script and copies them with the configs ``fit-KIND.toml`` into
the package's templates (``smcsim new fit-KIND`` writes them out). The data are synthetic:
the forward model with the "true" parameters below plus Gaussian noise with the stated level and
seed, so a fit of them must find the true values within its
standard errors. The true values are illustrative smcsim choices, not the thesis's
(its fitted values are lost).

* heat (thesis 7.1.1): a stack of 10 sheets, D_s = 11 mm, sensors T1 ... T10 at
  z = 0, 1.1, ..., 9.9 mm on a plate at 145 C, 23 C at the start, rho = 1900 kg/m^3,
  c_p = 1530 J/(kg K), true kappa = 0.45 W/(m K), k_T = 600 W/(m^2 K);
  :func:`smcsim.characterization.heat.sensor_temperatures` (conduction_1d, 128 cells)
  every 0.5 s over 60 s; noise 0.3 K (seed 1).
* viscosity (7.1.2): Cross-WLF with the smcsim defaults (D1 = 2e6 Pa s, A1 = 10,
  A2 = 51.6 K, T_star = 293.15 K, n = 0.3, tau_star = 30 kPa, shear_rate_min = 0.1 1/s) at
  20, 40 and 80 C, three specimens each, 13 shear rates 0.1 ... 100 1/s; multiplicative
  noise ``eta (1 + 0.05 N(0, 1))`` (5 %, seed 2).
* compaction (7.1.3): the 1D press model :func:`smcsim.rheometer.model.simulate` of a
  full-coverage 800 mm x 450 mm stack of h0 = 3.6 mm closing at 1 mm/s to the strain
  -0.3, Newtonian paste 1e4 Pa s, true equation of state the table
  ``p = 0.5 MPa (exp(-de / 0.1) - 1)`` at the strains -0.35, -0.3, ..., 0; force noise
  0.5 % of the maximum force (seed 3), the gap exact.
* friction (7.1.4): the 1D press model of the press rheometer (800 mm x 450 mm mold,
  ten sensors P1 ... P10 of thesis Fig. 7.6) at 75 % coverage, a stack of 3.3333 mm
  closing at 1 mm/s to 2.6 mm (before the mold fills), Newtonian paste 1e4 Pa s, linear
  equation of state of 190 MPa, true friction hydrodynamic lambda = 3 MN s/m^3; 20 cells,
  0.02 s steps, rows every 0.02 s; noise 1 % of the maximum force and of the largest
  sensor pressure (seed 4).
* patch (7.2): the UD patch model (:mod:`smcsim.characterization.patch`, the built-in
  ``patch_bias_extension`` case at 20 C) with 12.3 x 13.3 mm elements (the matrix fracture
  energy raised to 3 kJ/m^2 for that mesh) and 8 steps per run, true matrix shear modulus
  0.25 GPa and viscosity 3e6 Pa s; bias-extension curves at 500 and 50 mm/min to 0.6 mm
  (before the matrix damage starts), rows every 0.05 mm; force noise 1 N (seed 5).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from smcsim.characterization.friction import RunData, run_model, run_setup
from smcsim.characterization.heat import sensor_temperatures
from smcsim.characterization.patch import case_data, run_case, run_curve
from smcsim.press import Press, PressProfile
from smcsim.rheology.eos import TabulatedEOS
from smcsim.rheology.paste import CrossWLFViscosity, NewtonianViscosity
from smcsim.rheology.thermal import ThermalProperties
from smcsim.rheometer.model import RheometerSetup, simulate

HERE = Path(__file__).resolve().parent
TEMPLATES = HERE.parents[1] / "src" / "smcsim" / "characterization" / "templates"

HEAT_TRUE = {"conductivity": 0.45, "gap_conductance": 600.0}
HEAT_NOISE_K = 0.3
VISCOSITY_TRUE = CrossWLFViscosity()
VISCOSITY_NOISE = 0.05
COMPACTION_STRAINS = np.linspace(-0.35, 0.0, 8)
COMPACTION_NOISE = 0.005
AREA = (0.8, 0.45)
FRICTION_TRUE = {
    "coefficient": 3.0e6,
    "sticking_stress": 0.0,
    "exponent": 1.0,
    "transition_speed": 1e-3,
    "viscosity": 1e4,
    "bulk_modulus": 1.9e8,
}
FRICTION_SENSORS = (0.032, 0.146, 0.248, 0.35, 0.45, 0.552, 0.604, 0.654, 0.709, 0.764)
FRICTION_NOISE = 0.01
PATCH_TRUE = {"shear_modulus": 2.5e8, "viscosity": 3.0e6}
PATCH_SPEEDS = (500.0 / 6e4, 50.0 / 6e4)  # m/s
PATCH_NOISE_N = 1.0


def compaction_true_eos() -> TabulatedEOS:
    """The true equation of state of the compaction example."""
    pressures = 0.5e6 * np.expm1(-COMPACTION_STRAINS / 0.1)
    return TabulatedEOS(strains=COMPACTION_STRAINS.tolist(), pressures=pressures.tolist())


def compaction_run(
    eos: TabulatedEOS,
    *,
    initial_gap: float = 3.6e-3,
    viscosity: float = 1e4,
    final_strain: float = -0.3,
    speed: float = 1e-3,
    time_step: float = 0.01,
):
    """``(time s, gap m, force N)`` of the full-coverage stack (as long as the mold: the
    1D model starts it filled) pressed with the 1D model."""
    length, width = AREA
    setup = RheometerSetup(
        mold_length=length,
        width=width,
        stack_length=length,
        initial_gap=initial_gap,
        press=Press(profile=PressProfile(gaps=(1e-4, initial_gap), speeds=(speed, speed))),
        viscosity=NewtonianViscosity(viscosity=viscosity),
        eos=eos,
        orientation_model=None,
        cells=4,
        time_step=time_step,
        final_gap=initial_gap * np.exp(final_strain),
    )
    history = simulate(setup)
    return history.column("time_s"), history.column("gap_m"), history.column("force_N")


def write_heat(folder: Path) -> None:
    rng = np.random.default_rng(1)
    times = np.arange(0.0, 60.0 + 1e-9, 0.5)
    positions = np.arange(10) * 1.1e-3
    properties = ThermalProperties(density=1900.0, heat_capacity=1530.0, **HEAT_TRUE)
    T = sensor_temperatures(
        times,
        positions,
        thickness=11e-3,
        properties=properties,
        plate_temperature=418.15,
        initial_temperature=296.15,
        cells=128,
    )
    T = T + rng.normal(0.0, HEAT_NOISE_K, T.shape)
    header = "time [s]," + ",".join(f"T{k + 1} [C]" for k in range(10))
    rows = [
        f"{t:.2f}," + ",".join(f"{v - 273.15:.3f}" for v in row)
        for t, row in zip(times, T, strict=True)
    ]
    (folder / "heat.csv").write_text(header + "\n" + "\n".join(rows) + "\n")


def write_viscosity(folder: Path) -> None:
    rng = np.random.default_rng(2)
    rates = np.geomspace(0.1, 100.0, 13)
    lines = ["temperature [C],specimen [-],shear_rate [1/s],viscosity [kPa s]"]
    for celsius in (20.0, 40.0, 80.0):
        for specimen in (1, 2, 3):
            eta = VISCOSITY_TRUE(np.full_like(rates, celsius + 273.15), rates)
            eta = eta * (1.0 + VISCOSITY_NOISE * rng.normal(size=rates.size))
            lines += [
                f"{celsius:.1f},{specimen},{r:.6g},{e / 1e3:.6g}"
                for r, e in zip(rates, eta, strict=True)
            ]
    (folder / "viscosity.csv").write_text("\n".join(lines) + "\n")


def write_compaction(folder: Path) -> None:
    rng = np.random.default_rng(3)
    time, gap, force = compaction_run(compaction_true_eos())
    force = force + COMPACTION_NOISE * force.max() * rng.normal(size=force.size)
    lines = ["time [s],gap [mm],force [kN]"]
    lines += [
        f"{t:.4f},{h * 1e3:.6f},{f / 1e3:.4f}" for t, h, f in zip(time, gap, force, strict=True)
    ]
    (folder / "compaction.csv").write_text("\n".join(lines) + "\n")


def friction_run(values: dict[str, float], *, cells: int = 20, time_step: float = 0.02):
    """``(time s, gap m, force N, pressures Pa (n, 10))`` of the 75 % press rheometer run."""
    initial_gap, final_gap, speed = 3.3333e-3, 2.6e-3, 1e-3
    time = np.arange(0.0, (initial_gap - final_gap) / speed + 1e-9, 0.02)
    gap = initial_gap - speed * time
    run = RunData(1, 0.75, initial_gap, time, gap, np.zeros_like(time), np.zeros((time.size, 0)))
    setup = run_setup(
        run,
        values,
        law="hydrodynamic",
        length=AREA[0],
        width=AREA[1],
        sensors=FRICTION_SENSORS,
        cells=cells,
        time_step=time_step,
    )
    force, pressures = run_model(setup, time)
    return time, gap, force, pressures


def write_friction(folder: Path) -> None:
    rng = np.random.default_rng(4)
    time, gap, force, pressures = friction_run(FRICTION_TRUE)
    force = force + FRICTION_NOISE * force.max() * rng.normal(size=force.shape)
    pressures = pressures + FRICTION_NOISE * pressures.max() * rng.normal(size=pressures.shape)
    header = "run [-],time [s],gap [mm],force [kN]," + ",".join(
        f"P{k + 1} [bar]" for k in range(len(FRICTION_SENSORS))
    )
    rows = [
        f"1,{t:.3f},{h * 1e3:.6f},{f / 1e3:.3f}," + ",".join(f"{v / 1e5:.4f}" for v in p)
        for t, h, f, p in zip(time, gap, force, pressures, strict=True)
    ]
    (folder / "friction.csv").write_text(header + "\n" + "\n".join(rows) + "\n")


def write_patch(folder: Path) -> None:
    rng = np.random.default_rng(5)
    displacement = np.arange(1, 13) * 0.05e-3
    data = case_data(None)
    lines = ["run [-],displacement [mm],force [N]"]
    for run, speed in enumerate(PATCH_SPEEDS, start=1):
        case = run_case(
            data,
            PATCH_TRUE,
            displacement=float(displacement[-1]),
            speed=speed,
            steps=8,
            element_size=0.0125,
            material={"matrix": {"fracture_energy": 3.0e3}},
        )
        force, _ = run_curve(case, displacement)
        force = force + PATCH_NOISE_N * rng.normal(size=force.size)
        lines += [f"{run},{d * 1e3:.3f},{f:.3f}" for d, f in zip(displacement, force, strict=True)]
    (folder / "patch.csv").write_text("\n".join(lines) + "\n")


def main() -> None:
    for write in (write_heat, write_viscosity, write_compaction, write_friction, write_patch):
        write(HERE)
    for name in (
        "heat.csv",
        "viscosity.csv",
        "compaction.csv",
        "friction.csv",
        "patch.csv",
        "fit-heat.toml",
        "fit-viscosity.toml",
        "fit-compaction.toml",
        "fit-friction.toml",
        "fit-patch.toml",
    ):
        shutil.copyfile(HERE / name, TEMPLATES / name)
    print(
        "wrote heat.csv, viscosity.csv, compaction.csv, friction.csv, patch.csv to "
        f"{HERE} and {TEMPLATES}"
    )


if __name__ == "__main__":
    main()
