"""UD patch material: hyperviscoelastic ply with matrix and stitching-yarn damage
(thesis chapter 6, section 7.2; physics.md section 6).

One ply is a UD layer (carbon fibers along p_F in a B-staged matrix) and a stitching
layer (glass yarn perpendicular to p_F, no matrix), thesis Fig. 6.3. Everything is
written in the reference material frame (1 = p_F, 2 = in-plane transverse = the yarn)
with the membrane Green-Lagrange strain ``e = (E_11, E_22, 2 E_12)`` and the second
Piola-Kirchhoff stress ``s = (S_11, S_22, S_12)`` (plane stress). The ply stress is

    S = S_e + S_v + S_r + S_y                                           (6.2)

* S_e, the elastic matrix, linear in E (St. Venant-Kirchhoff type) with the damaged
  moduli ``E_M_check = (1 - D_M) E_M``, ``G_M_check = (1 - D_M) G_M`` (6.3, 6.12):
  ``S_11 = E'(E_11 + nu E_22)``, ``S_22 = E'(E_22 + nu E_11)``, ``S_12 = G 2 E_12``,
  ``E' = E_M_check / (1 - nu^2)``. [smcsim choice: the thesis's law (6.3) is lost; it
  takes E_M and G_M as independent inputs, which an isotropic law with a Poisson
  coupling cannot do for the fitted values, so the default nu is 0 (then the thickness
  does not change in plane stress).]
* S_v, the viscous matrix (6.4): ``S_v = F^-1 (2 eta_M_check F^-T E_dot F^-1) F^-T
  = 2 eta_M_check C^-1 E_dot C^-1`` with ``eta_M_check = (1 - D_M) eta_M`` and the rate
  ``E_dot = (E - E_prev) / dt`` (backward Euler).
* S_r, the carbon reinforcement along the current fiber direction F p_F: ``S_r =
  E_F0 E_11 p_F (x) p_F`` (its push-forward is a stress along F p_F). No carbon damage
  (thesis 7.2.2); by default it carries compression too (the B-stage matrix supports
  the tows) [smcsim choice].
* S_y, the stitching yarn along the transverse axis: ``S_22 += E_S_check <E_22>`` with
  ``E_S_check = (1 - D_S) E_S`` (6.15), tension only (a yarn without matrix buckles)
  [smcsim choice].

Stresses are smeared over the whole ply thickness t: Table 7.8 was identified on the
ply (the measured transverse stiffness 1.3 GPa = E_M + E_S = 1.0 + 0.3 GPa), so both
layers use t and the membrane resultant is ``N = t S`` (N/m).

Damage (6.6 - 6.15, linear softening on an equivalent displacement, Fig. 6.2), per
Gauss point, from the undamaged (effective) elastic stress ``s_hat`` of each mode:

* matrix (UD layer): ``f_M = (<S22>/Y22)^2 + (S12/Y12)^2`` (Hashin type; for S22 <= 0
  only the shear term), ``delta_M = l_c sqrt(<E22>^2 + gamma12^2)``,
  ``sigma_M = l_c (<S22><E22> + S12 gamma12) / delta_M`` with gamma12 = 2 E12,
* stitching yarn: ``f_S = (<S_y>/Y_S)^2``, ``delta_S = l_c <E22>`` (6.14: the yarn lies
  along axis 2 of the UD frame, which is why 6.14 reads E22), ``sigma_S = S_y``,
* onset where f reaches 1: ``delta_0 = delta / sqrt(f)``, ``sigma_0 = sigma / sqrt(f)``
  (exact for the linear elastic stress at the current mode mix), failure
  ``delta_f = 2 W / sigma_0`` (6.14),
* ``D = delta_f (delta - delta_0) / (delta (delta_f - delta_0))`` clipped to [0, 1] for
  ``f >= 1`` (``D = 1`` past onset when ``delta_f = delta_0``: sudden failure), never
  decreasing: ``D = max(D_prev, D)``.

[smcsim choice: the criteria use the second Piola-Kirchhoff components in the material
frame; they equal the thesis's elastic Cauchy components at small strain and are work
conjugate to the Green strain of delta, so the dissipated energy per crack area is W
exactly under any stretch; both are objective.] The characteristic length is
``l_c = sqrt(A)`` of the element. A fracture energy below the elastic energy at onset,
``W < Y^2 l_c / (2 E)``, would snap back: :meth:`PatchMaterial.check_element_size`
refuses it and gives the element size that would work.

Temperature (7.2.2): every matrix property is given at 20 C and 80 C and interpolated
linearly in between, constant outside [smcsim choice]; the yarn and carbon are
temperature independent.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from smcsim.core import validate

__all__ = [
    "FiberProperties",
    "MatrixProperties",
    "PatchMaterial",
    "ply_stress",
    "ply_stress_and_tangent",
]

T_LOW = 293.15  # K, 20 C
T_HIGH = 353.15  # K, 80 C

Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
PositivePair = tuple[Positive, Positive]
NonNegativePair = tuple[NonNegative, NonNegative]


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class MatrixProperties(_Frozen):
    """B-stage matrix of the UD layer; pairs are (20 C, 80 C) values.

    ``modulus`` E_M (Pa) and ``tensile_strength`` Y22 (Pa): thesis 7.2.2 (1.0 GPa and
    16 MPa at 20 C, 1/10 at 80 C). The shear values (Table 7.9), the viscosity and the
    fracture energy are lost in the thesis text; the defaults are smcsim choices:
    ``shear_modulus`` G_M 0.2 GPa and ``shear_strength`` Y12 6 MPa at 20 C (the ranges
    of the thesis's bias-extension plots, Figs. 7.17 - 7.19), reduced to 1/10 at 80 C
    like the tensile values; ``viscosity`` eta_M 2e6 / 2e5 Pa s (illustrative: a few
    percent of the elastic stress at the 500 mm/min bias-extension rate);
    ``fracture_energy`` W_M 1 kJ/m^2 (= 1 mJ/mm^2, for both temperatures).
    ``poisson_ratio`` nu in [0, 0.5) (module docstring).
    """

    modulus: PositivePair = (1.0e9, 1.0e8)
    shear_modulus: PositivePair = (2.0e8, 2.0e7)
    poisson_ratio: Annotated[float, Field(ge=0.0, lt=0.5)] = 0.0
    viscosity: NonNegativePair = (2.0e6, 2.0e5)
    tensile_strength: PositivePair = (1.6e7, 1.6e6)
    shear_strength: PositivePair = (6.0e6, 6.0e5)
    fracture_energy: Positive = 1.0e3


class FiberProperties(_Frozen):
    """A fiber family: ``modulus`` in Pa, ``strength`` in Pa (None: never fails),
    ``fracture_energy`` in J/m^2, ``compression``: whether it carries compression."""

    modulus: Positive
    strength: Positive | None = None
    fracture_energy: Positive = 1.0e3
    compression: bool = True


class PatchMaterial(_Frozen):
    """One ply of the UD patch (module docstring). Defaults: ZOLTEK UD300 in B-stage,
    thesis Table 7.8 (carbon 14 GPa without failure, stitching yarn 0.3 GPa and 3 MPa,
    tension only), ply thickness 0.45 mm (the thesis's specimens). ``stitching = None``
    (``false`` in a case file) leaves the stitching layer out. The stitching fracture
    energy (lost in the text) is an smcsim default of 0.5 kJ/m^2. ``max_damage`` caps
    D_M and D_S [smcsim choice, 0.999: a fully broken point keeps 0.1 % of its
    stiffness, so the implicit tangent has no zero-energy modes; 1 gives complete
    failure]. ``damage_viscosity`` eta_D in s
    is the viscous regularisation of damage [smcsim choice, 0 = none; the thesis's
    explicit solver needs none]: ``D_n+1 = (D_n + dt/eta_D max(D_n, D_trial)) /
    (1 + dt/eta_D)`` (backward Euler of ``D_dot = (D_trial - D) / eta_D``), which keeps
    Newton converging through softening when the time step is cut below eta_D."""

    thickness: Positive = 0.45e-3
    max_damage: Annotated[float, Field(gt=0.0, le=1.0)] = 0.999
    damage_viscosity: NonNegative = 0.0
    matrix: MatrixProperties = Field(default_factory=MatrixProperties)
    carbon: FiberProperties = Field(default_factory=lambda: FiberProperties(modulus=14.0e9))
    stitching: FiberProperties | None = Field(
        default_factory=lambda: FiberProperties(
            modulus=0.3e9, strength=3.0e6, fracture_energy=0.5e3, compression=False
        )
    )

    @field_validator("stitching", mode="before")
    @classmethod
    def _no_stitching(cls, value):
        return None if value is False else value

    @model_validator(mode="after")
    def _carbon_never_fails(self) -> PatchMaterial:
        if self.carbon.strength is not None:
            raise validate.error(
                "carbon.strength",
                self.carbon.strength,
                "carbon fiber damage is not modelled, thesis 7.2.2",
                "unset",
                "Pa",
            )
        return self

    def properties(self, temperature: np.ndarray) -> dict[str, np.ndarray]:
        """Material arrays at ``temperature`` (g,) in K for :func:`ply_stress`."""
        temperature = np.asarray(temperature, dtype=float)
        weight = np.clip((temperature - T_LOW) / (T_HIGH - T_LOW), 0.0, 1.0)

        def at(pair: tuple[float, float]) -> np.ndarray:
            return (1.0 - weight) * pair[0] + weight * pair[1]

        m = self.matrix
        yarn = self.stitching
        zero = np.zeros_like(weight)
        return {
            "matrix_modulus": at(m.modulus),
            "shear_modulus": at(m.shear_modulus),
            "poisson_ratio": zero + m.poisson_ratio,
            "viscosity": at(m.viscosity),
            "tensile_strength": at(m.tensile_strength),
            "shear_strength": at(m.shear_strength),
            "matrix_fracture_energy": zero + m.fracture_energy,
            "carbon_modulus": zero + self.carbon.modulus,
            "carbon_compression": zero + float(self.carbon.compression),
            "yarn_modulus": zero + (yarn.modulus if yarn else 0.0),
            "yarn_strength": zero + (yarn.strength or np.inf if yarn else np.inf),
            "yarn_fracture_energy": zero + (yarn.fracture_energy if yarn else 1.0),
            "yarn_compression": zero + float(yarn.compression if yarn else False),
            "max_damage": zero + self.max_damage,
            "damage_viscosity": zero + self.damage_viscosity,
        }

    def largest_element_size(self, temperature: float) -> dict[str, float]:
        """Largest characteristic length l_c (m) per damage mode without snap-back:
        ``l_c <= 2 E W / Y^2`` (the elastic energy per crack area at onset,
        ``Y^2 l_c / (2 E)``, must not exceed the fracture energy W). For the mixed
        matrix criterion the largest onset energy is that of a pure mode, so the two
        pure modes bound every mix."""
        p = {k: float(v) for k, v in self.properties(np.array(temperature)).items()}
        transverse = p["matrix_modulus"] / (1.0 - p["poisson_ratio"] ** 2)
        sizes = {
            "matrix tension (matrix.fracture_energy)": 2.0
            * transverse
            * p["matrix_fracture_energy"]
            / p["tensile_strength"] ** 2,
            "matrix shear (matrix.fracture_energy)": 2.0
            * p["shear_modulus"]
            * p["matrix_fracture_energy"]
            / p["shear_strength"] ** 2,
        }
        if self.stitching is not None and self.stitching.strength is not None:
            sizes["stitching yarn (stitching.fracture_energy)"] = (
                2.0 * p["yarn_modulus"] * p["yarn_fracture_energy"] / p["yarn_strength"] ** 2
            )
        return sizes

    def check_element_size(self, characteristic_length: float, temperature: float) -> None:
        """``ValueError`` when elements of ``characteristic_length`` (m) would snap back
        in some damage mode at ``temperature`` (K); the message gives the size that
        would work and the fracture energy that this size needs."""
        for mode, size in self.largest_element_size(temperature).items():
            if characteristic_length > size * (1.0 + 1e-9):
                raise ValueError(
                    f"the fracture energy of {mode} is too small for elements of "
                    f"{characteristic_length * 1e3:.4g} mm at {temperature - 273.15:.4g} C: the "
                    f"softening would snap back (the elastic energy at onset exceeds the "
                    f"fracture energy); use elements of at most {size * 1e3:.4g} mm or a "
                    f"fracture energy at least {characteristic_length / size:.4g} times larger"
                )


def _damage(delta, criterion, sigma, energy, previous, cap, relaxation):
    """Linear-softening damage (6.8 - 6.11) from the equivalent displacement ``delta``,
    the failure index ``criterion`` f, the equivalent stress ``sigma`` and the fracture
    energy: ``D = max(previous, min(D_trial, cap))``, relaxed towards that value with
    ``relaxation = dt / eta_D`` (inf without regularisation)."""
    started = (criterion >= 1.0) & (delta > 0.0)
    root = np.sqrt(np.where(started, criterion, 1.0))
    onset = delta / root
    onset_stress = np.where(started, sigma / root, 1.0)
    failure = 2.0 * energy / np.maximum(onset_stress, 1e-300)
    span = failure - onset
    brittle = span <= 1e-12 * np.maximum(failure, 1e-300)
    safe_delta = np.where(delta > 0.0, delta, 1.0)
    softening = failure * (delta - onset) / (safe_delta * np.where(brittle, 1.0, span))
    value = np.where(brittle, 1.0, np.clip(softening, 0.0, 1.0))
    target = np.maximum(previous, np.minimum(np.where(started, value, 0.0), cap))
    finite = np.isfinite(relaxation)
    weight = np.where(finite, relaxation, 1.0)
    return np.where(finite, (previous + weight * target) / (1.0 + weight), target)


def ply_stress(strain, previous_strain, dt, damage, props, lengths):
    """Second Piola-Kirchhoff ply stress and the damage update (module docstring).

    ``strain``, ``previous_strain`` (g, 3) Voigt Green strains (E11, E22, 2 E12) in the
    material frame; ``dt`` s (> 0; the viscous term uses (E - E_prev) / dt); ``damage``
    (g, 2) the converged (D_M, D_S) of the previous step; ``props`` from
    :meth:`PatchMaterial.properties`; ``lengths`` (g,) l_c in m. Returns ``stress (g, 3)``
    in Pa, the new damage (g, 2) and the effective elastic matrix stress (g, 3).
    """
    e11, e22, g12 = strain[:, 0], strain[:, 1], strain[:, 2]
    with np.errstate(divide="ignore"):
        relaxation = dt / props["damage_viscosity"]
    nu = props["poisson_ratio"]
    plane = props["matrix_modulus"] / (1.0 - nu**2)
    s_matrix = np.stack([plane * (e11 + nu * e22), plane * (e22 + nu * e11)], -1)
    s_matrix = np.concatenate([s_matrix, (props["shear_modulus"] * g12)[:, None]], -1)
    tension22 = np.maximum(e22, 0.0)
    s22 = np.maximum(s_matrix[:, 1], 0.0)
    f_matrix = (s22 / props["tensile_strength"]) ** 2 + (
        s_matrix[:, 2] / props["shear_strength"]
    ) ** 2
    delta_matrix = lengths * np.sqrt(tension22**2 + g12**2)
    safe = np.where(delta_matrix > 0.0, delta_matrix, 1.0)
    sigma_matrix = lengths * (s22 * tension22 + s_matrix[:, 2] * g12) / safe
    d_matrix = _damage(
        delta_matrix,
        f_matrix,
        sigma_matrix,
        props["matrix_fracture_energy"],
        damage[:, 0],
        props["max_damage"],
        relaxation,
    )
    yarn_strain = np.where(props["yarn_compression"] > 0.0, e22, tension22)
    s_yarn = props["yarn_modulus"] * yarn_strain
    f_yarn = (np.maximum(s_yarn, 0.0) / props["yarn_strength"]) ** 2
    d_yarn = _damage(
        lengths * tension22, f_yarn, np.maximum(s_yarn, 0.0), props["yarn_fracture_energy"],
        damage[:, 1], props["max_damage"], relaxation,
    )  # fmt: skip
    carbon_strain = np.where(props["carbon_compression"] > 0.0, e11, np.maximum(e11, 0.0))
    stress = (1.0 - d_matrix)[:, None] * s_matrix
    stress[:, 0] += props["carbon_modulus"] * carbon_strain
    stress[:, 1] += (1.0 - d_yarn) * s_yarn
    stress += (1.0 - d_matrix)[:, None] * _viscous(strain, previous_strain, dt, props["viscosity"])
    return stress, np.stack([d_matrix, d_yarn], -1), s_matrix


def _viscous(strain, previous_strain, dt, viscosity):
    """``S_v = 2 eta C^-1 E_dot C^-1`` (6.4) in Voigt form, undamaged (g, 3)."""
    rate = (strain - previous_strain) / dt
    c11, c22, c12 = 1.0 + 2.0 * strain[:, 0], 1.0 + 2.0 * strain[:, 1], strain[:, 2]
    det = c11 * c22 - c12**2
    i11, i22, i12 = c22 / det, c11 / det, -c12 / det
    r11, r22, r12 = rate[:, 0], rate[:, 1], 0.5 * rate[:, 2]
    # C^-1 R C^-1 with the symmetric C^-1 = [[i11, i12], [i12, i22]], R = [[r11, r12], ...]
    a11 = i11 * r11 + i12 * r12
    a12 = i11 * r12 + i12 * r22
    a21 = i12 * r11 + i22 * r12
    a22 = i12 * r12 + i22 * r22
    s11 = a11 * i11 + a12 * i12
    s22 = a21 * i12 + a22 * i22
    s12 = a11 * i12 + a12 * i22
    return 2.0 * viscosity[:, None] * np.stack([s11, s22, s12], -1)


def ply_stress_and_tangent(strain, previous_strain, dt, damage, props, lengths, step=1e-8):
    """:func:`ply_stress` plus the consistent tangent ``dS/de (g, 3, 3)`` (Pa per unit
    Voigt strain) by central differences of the whole update, damage included (the
    kinks of the damage history make a closed form piecewise; differences of the batched
    kernel keep one code path). Returns (stress, damage, effective matrix stress, tangent).
    """
    count = strain.shape[0]
    shifts = np.concatenate([np.zeros((1, 3)), step * np.eye(3), -step * np.eye(3)])
    stacked = (strain[None, :, :] + shifts[:, None, :]).reshape(-1, 3)

    def tile(array):
        return np.tile(array, (7,) + (1,) * (array.ndim - 1))

    stress, new_damage, effective = ply_stress(
        stacked, tile(previous_strain), dt, tile(damage),
        {k: tile(v) for k, v in props.items()}, tile(lengths),
    )  # fmt: skip
    stress = stress.reshape(7, count, 3)
    tangent = (stress[1:4] - stress[4:7]).transpose(1, 2, 0) / (2.0 * step)
    return stress[0], new_damage[:count], effective[:count], tangent
