"""The bundles' linear system of one step with implicit contacts (physics.md 5.5, thesis
5.23 - 5.41).

Without contacts each chain's force balance is its own block-tridiagonal system
``(D + K) v = r`` (:mod:`smcsim.bundles.chains`). The implicit contacts
(:func:`smcsim.bundles.contacts.contact_couplings`) add the pair operator ``L``, which
couples the chains that touch or lubricate each other:

    (D + K + L) v = r,    r = D u + F + T,

``D`` the node drag, ``K = dt E A / l0 p p`` the implicit truss, ``F`` the explicit node
forces (the contacts' normal penalty at the step's start, bending), ``T`` the truss
forces at the current lengths. The matrix is symmetric positive definite (``D`` is, ``K``
and ``L`` are semi-definite). Solvers (:data:`SOLVERS`; ``bench/bundle_system.py``
compares them on thesis-sized systems):

- ``"direct"``: a sparse LU factorisation (SuperLU, symmetric mode) of the assembled
  matrix in a nested-dissection order of the node graph (METIS), done once per step and
  applied to every right-hand side: exact, and the cheapest where a step solves many
  (the two-way coupled solve applies it in every Krylov product);
- ``"amg"``: conjugate gradients preconditioned by smoothed aggregation (pyamg, the three
  translations as near-null space);
- ``"chains"``: conjugate gradients preconditioned by the chains' elimination
  ``(D + K)^-1`` (no setup beyond it);
- ``"chains_diagonal"``: the same with ``L``'s node-diagonal 3 x 3 blocks added to the drag;
- ``"auto"`` (default): ``direct`` up to :data:`DIRECT_LIMIT` unknowns, ``amg`` beyond.

Measured (``bench/bundle_system.py``, 2-core VM; the thesis's linear compression stack,
25 mm bundles of 0.2 mm equivalent diameter, widths 0.25 / 0.5 / 1.5 mm): at 10 % (16000
segments, 48000 unknowns) the direct solve takes 4.4 / 0.67 / 0.16 s to factor (SuperLU's
own COLAMD order: 61 / 3.1 / 0.08 s) and 37 / 14 / 5 ms per further solve, against 4.1 /
2.5 / 1.8 s for AMG-CG and 5.2 / 3.1 / 3.6 s for chain-CG (120 / 81 / 98 and 626 / 386 /
435 iterations); at 25 % (40000 segments, 4.6 / 2.1 / 0.7 contacts per segment) 234 /
32 / 1.5 s to factor against 7.5 / 5.0 / 6.6 s for one chain-diagonal CG solve. The
factorisation wins where a step solves many right-hand sides and the contacts are
sparse; the cost of every method grows steeply with the contacts per segment (the
random_stack case's 25 % stack of single segments, 115000 pairs among 17900 segments:
14 - 30 s per solve with any of them).

The solves are deterministic (the same inputs give the same bits), so a two-way coupled
run's bundles move with the velocities the coupled flow solve eliminated.
Units: N, m, s.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from smcsim.bundles.chains import ChainFactors, solve_chains
from smcsim.bundles.contacts import ContactCoupling
from smcsim.core import validate

__all__ = [
    "DIRECT_LIMIT",
    "SOLVERS",
    "BundleSystem",
    "BundleSystemError",
    "WallCoupling",
    "truss_forces",
]

SOLVERS = ("auto", "direct", "amg", "chains", "chains_diagonal")
"""Solvers of :class:`BundleSystem` (module docstring)."""
DIRECT_LIMIT = 150_000
"""Largest unknown count (3 per node) ``"auto"`` factorises [smcsim choice: the 25 %
linear compression, 123000 unknowns, takes 1.2 GB]."""


class BundleSystemError(RuntimeError):
    """The conjugate gradients did not reach the tolerance within the iteration limit."""


def truss_forces(
    offsets: NDArray[np.int64],
    nodes: NDArray[np.float64],
    rest_length: NDArray[np.float64],
    axial_stiffness: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Truss forces ``T`` (N, 3) N at the current lengths: segment s between nodes a, b with
    direction p pulls a by ``+T_s p`` and b by ``-T_s p``, ``T_s = E A / l0 (|x_b - x_a| -
    l0)`` (:mod:`smcsim.bundles.chains`). ``offsets`` (B + 1,), ``nodes`` (N, 3) m,
    ``rest_length`` (S,) m, ``axial_stiffness`` (B,) N."""
    offsets = np.asarray(offsets, dtype=np.int64)
    counts = np.diff(offsets)
    bundle = np.repeat(np.arange(len(counts)), np.maximum(counts - 1, 0))
    last = np.zeros(len(nodes), dtype=bool)
    last[offsets[1:] - 1] = True
    start = np.flatnonzero(~last)
    vectors = nodes[start + 1] - nodes[start]
    length = np.linalg.norm(vectors, axis=1)
    tension = np.asarray(axial_stiffness)[bundle] / rest_length * (length - rest_length)
    pull = (tension / length)[:, None] * vectors
    out = np.zeros_like(nodes)
    np.add.at(out, start, pull)
    np.add.at(out, start + 1, -pull)
    return out


@dataclass(frozen=True)
class WallCoupling:
    """Penalty contacts of bundle nodes with the molds' surfaces, taken at the end of the
    step (backward Euler) [smcsim choice: replaces the position projection where the
    walls' reaction must reach the mold force].

    A node of thickness d_b touches the lower surface ``z_l`` when ``z - d_b / 2 < z_l``
    and the upper one at the step's end ``z_u`` when ``z + d_b / 2 > z_u``; it is then
    pushed along z by ``f = K (z_t - z) - K dt v_z`` with the target ``z_t = z_l + d_b / 2``
    or ``z_u - d_b / 2``: the penalty ``K`` of the overlap the node would have after the
    step. Its reaction acts on the mold; the upper mold's share enters the press force.
    Where a gap is thinner than a node both act (it settles between them).

    ``nodes`` (W,) the touching nodes, ``target`` (W,) m, ``upper`` (W,) bool (the upper
    mold), ``stiffness`` K N/m, ``dt`` s, ``node_count`` N."""

    nodes: NDArray[np.int64]
    target: NDArray[np.float64]
    upper: NDArray[np.bool_]
    stiffness: float
    dt: float
    node_count: int
    positions: NDArray[np.float64]
    """z (W,) m of the touching nodes at the step's start."""

    @classmethod
    def build(
        cls, nodes: NDArray[np.float64], thickness: NDArray[np.float64], lower, upper,
        stiffness: float, dt: float,
    ) -> WallCoupling:  # fmt: skip
        """The touching nodes of ``nodes`` (N, 3) m with node ``thickness`` (N,) m between
        the surfaces ``lower`` (N,) m (at the nodes' x, y) and ``upper`` (N,) m (at the
        step's end)."""
        validate.positive("WallCoupling.stiffness", stiffness, "N/m")
        validate.positive("WallCoupling.dt", dt, "s")
        z = nodes[:, 2]
        half = 0.5 * np.asarray(thickness, dtype=float)
        low = np.flatnonzero(z - half < lower)
        high = np.flatnonzero(z + half > upper)
        index = np.concatenate([low, high]).astype(np.int64)
        target = np.concatenate([lower[low] + half[low], upper[high] - half[high]])
        is_upper = np.concatenate([np.zeros(len(low), bool), np.ones(len(high), bool)])
        return cls(index, target, is_upper, float(stiffness), float(dt), len(nodes), z[index])

    @property
    def forces(self) -> NDArray[np.float64]:
        """The explicit part ``K (z_t - z)`` along z (N, 3) N."""
        out = np.zeros((self.node_count, 3))
        np.add.at(out[:, 2], self.nodes, self.stiffness * (self.target - self.positions))
        return out

    def apply(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``W x`` (N, 3) N: ``K dt x_z`` on the touching nodes."""
        out = np.zeros((self.node_count, 3))
        np.add.at(out[:, 2], self.nodes, self.stiffness * self.dt * x[self.nodes, 2])
        return out

    def diagonal(self) -> NDArray[np.float64]:
        """``K dt`` per node (N,) N s/m (summed where both molds touch)."""
        out = np.zeros(self.node_count)
        np.add.at(out, self.nodes, self.stiffness * self.dt)
        return out

    def node_forces(self, velocities: NDArray[np.float64]) -> NDArray[np.float64]:
        """The walls' z force (W,) N on each touching node at the step's ``velocities``."""
        return self.stiffness * (self.target - self.positions - self.dt * velocities[self.nodes, 2])

    def upper_reaction(self, velocities: NDArray[np.float64]) -> float:
        """The force (N, positive pressing) the nodes put on the upper mold."""
        return float(-np.sum(self.node_forces(velocities)[self.upper]))

    def lower_reaction(self, velocities: NDArray[np.float64]) -> float:
        """The force (N, positive downwards) the nodes put on the lower mold."""
        return float(np.sum(self.node_forces(velocities)[~self.upper]))


@dataclass
class BundleSystem:
    """``(D + W + K + L) v = r`` of one step (module docstring; ``W`` the walls' ``K dt``
    on the z diagonal of the nodes touching a mold, :class:`WallCoupling`).

    Args:
        offsets: (B + 1,) bundle node offsets.
        nodes: (N, 3) positions at the start of the step (m).
        drag: (N, 3, 3) node drag matrices (N s/m).
        rest_length: (S,) segment rest lengths (m).
        axial_stiffness: (B,) ``E A`` (N).
        dt: the step (s).
        contacts: the step's implicit contacts (None: none).
        solver: one of :data:`SOLVERS`.
        walls: the step's wall contacts (:class:`WallCoupling`; None: none).
        tolerance: relative residual of the conjugate gradients.
        max_iterations: their limit (:class:`BundleSystemError` beyond it).
    """

    offsets: NDArray[np.int64]
    nodes: NDArray[np.float64]
    drag: NDArray[np.float64]
    rest_length: NDArray[np.float64]
    axial_stiffness: NDArray[np.float64]
    dt: float
    contacts: ContactCoupling | None = None
    solver: str = "auto"
    walls: WallCoupling | None = None
    tolerance: float = 1.0e-10
    max_iterations: int = 2000
    iterations: list[int] = field(default_factory=list)
    """Conjugate-gradient iterations of each solve so far."""

    def __post_init__(self) -> None:
        validate.positive("BundleSystem.dt", self.dt, "s")
        validate.one_of("BundleSystem.solver", self.solver, SOLVERS)
        validate.positive("BundleSystem.tolerance", self.tolerance)
        self.offsets = np.ascontiguousarray(self.offsets, dtype=np.int64)
        self.nodes = np.ascontiguousarray(self.nodes, dtype=float)
        self.drag = np.ascontiguousarray(self.drag, dtype=float)
        # the walls' K dt on the z diagonal is a node-diagonal term like the drag
        self._diagonal = self.drag
        if self.walls is not None and len(self.walls.nodes):
            self._diagonal = self.drag.copy()
            self._diagonal[:, 2, 2] += self.walls.diagonal()
        self._chains = ChainFactors(self.offsets, self.nodes, self._diagonal, self.rest_length,
                                    self.axial_stiffness, self.dt)  # fmt: skip
        self._preconditioner = None
        self._lu = None
        if self.solver == "auto":
            self.solver = "direct" if 3 * len(self.nodes) <= DIRECT_LIMIT else "amg"

    @property
    def chains(self) -> ChainFactors:
        """The elimination of ``D + K`` (no contacts)."""
        return self._chains

    def truss_apply(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``K x`` (N, 3) N for node velocities ``x`` (N, 3) m/s."""
        _, _, coupling, direction = self._chains._parts
        relative = x[:-1] - x[1:]
        pull = (coupling[:-1] * np.einsum("na,na->n", direction[:-1], relative))[:, None]
        pull = pull * direction[:-1]
        out = np.zeros_like(x)
        out[:-1] += pull
        out[1:] -= pull
        return out

    def apply(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``(D + K + L) x`` (N, 3) N for node velocities ``x`` (N, 3) m/s."""
        out = np.einsum("nij,nj->ni", self._diagonal, x) + self.truss_apply(x)
        if self.contacts is not None:
            out += self.contacts.apply(x)
        return out

    def matrix(self):
        """``D + K + L`` as a scipy CSR matrix (3N, 3N), node by node (x, y, z)."""
        from scipy import sparse

        n = len(self.nodes)
        _, _, coupling, direction = self._chains._parts
        index = np.arange(3 * n).reshape(n, 3)
        rows = [np.broadcast_to(index[:, :, None], (n, 3, 3))]
        cols = [np.broadcast_to(index[:, None, :], (n, 3, 3))]
        values = [self._diagonal]
        kpp = coupling[:-1, None, None] * direction[:-1, :, None] * direction[:-1, None, :]
        for a, b, sign in ((0, 0, 1.0), (1, 1, 1.0), (0, 1, -1.0), (1, 0, -1.0)):
            rows.append(np.broadcast_to(index[a : n - 1 + a, :, None], kpp.shape))
            cols.append(np.broadcast_to(index[b : n - 1 + b, None, :], kpp.shape))
            values.append(sign * kpp)
        matrix = sparse.csr_matrix(
            (np.concatenate([v.ravel() for v in values]),
             (np.concatenate([r.ravel() for r in rows]),
              np.concatenate([c.ravel() for c in cols]))),
            shape=(3 * n, 3 * n),
        )  # fmt: skip
        if self.contacts is not None:
            matrix = matrix + self.contacts.matrix()
        return matrix.tocsr()

    def _precondition(self, r: NDArray[np.float64]) -> NDArray[np.float64]:
        if self.solver == "chains_diagonal":
            if self._preconditioner is None:
                self._preconditioner = ChainFactors(
                    self.offsets, self.nodes, self._diagonal + self.contacts.node_blocks(),
                    self.rest_length, self.axial_stiffness, self.dt,
                )  # fmt: skip
            return self._preconditioner.solve(r)
        if self.solver == "amg":
            if self._preconditioner is None:
                import pyamg

                near_null = np.tile(np.eye(3), (len(self.nodes), 1))
                self._preconditioner = pyamg.smoothed_aggregation_solver(
                    self.matrix(), B=near_null, strength=("symmetric", {"theta": 0.0}),
                    max_coarse=500,
                ).aspreconditioner(cycle="V")  # fmt: skip
            return self._preconditioner.matvec(r.ravel()).reshape(r.shape)
        return self._chains.solve(r)

    def node_graph(self):
        """The nodes' adjacency (N, N) scipy CSR without the diagonal: chain neighbours and
        the four nodes of every acting contact pair."""
        from scipy import sparse

        n = len(self.nodes)
        coupling = self._chains._parts[2]
        chain = np.flatnonzero(coupling[:-1] > 0.0)
        rows, cols = [chain], [chain + 1]
        if self.contacts is not None:
            four = self.contacts.nodes
            for k in range(4):
                for m in range(k + 1, 4):
                    rows.append(four[:, k])
                    cols.append(four[:, m])
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        keep = rows != cols
        rows, cols = rows[keep], cols[keep]
        graph = sparse.csr_matrix(
            (np.ones(2 * len(rows), dtype=np.int8),
             (np.concatenate([rows, cols]), np.concatenate([cols, rows]))), shape=(n, n),
        )  # fmt: skip
        graph.sum_duplicates()
        return graph

    def _factorise(self) -> None:
        import pymetis
        from scipy.sparse.linalg import splu

        graph = self.node_graph()
        # METIS's perm: row i of the ordered matrix is row perm[i] of the matrix
        order, _ = pymetis.nested_dissection(
            adjacency=pymetis.CSRAdjacency(graph.indptr, graph.indices)
        )
        order = np.asarray(order, dtype=np.int64)
        permutation = (3 * order[:, None] + np.arange(3)).ravel()
        matrix = self.matrix()[permutation][:, permutation].tocsc()
        self._lu = (permutation, splu(matrix, permc_spec="NATURAL", diag_pivot_thresh=0.0,
                                      options={"SymmetricMode": True}))  # fmt: skip

    def _direct(self, r: NDArray[np.float64]) -> NDArray[np.float64]:
        if self._lu is None:
            self._factorise()
        permutation, lu = self._lu
        out = np.empty(r.size)
        out[permutation] = lu.solve(np.ascontiguousarray(r.ravel()[permutation]))
        return out.reshape(r.shape)

    def solve(self, rhs: NDArray[np.float64]) -> NDArray[np.float64]:
        """``v = (D + K + L)^-1 rhs`` (N, 3) m/s for ``rhs`` (N, 3) N (no truss forces
        added: :func:`truss_forces` gives them). Without contacts the chains' elimination,
        the same numbers as :func:`~smcsim.bundles.chains.solve_chains` with
        ``tension=False``; with them the :attr:`solver`'s (module docstring)."""
        rhs = np.ascontiguousarray(rhs, dtype=float)
        if self.contacts is None:
            return self._chains.solve(rhs)
        if self.solver == "direct":
            self.iterations.append(0)
            return self._direct(rhs)
        norm = float(np.linalg.norm(rhs))
        v = self._precondition(rhs)
        if norm == 0.0:
            self.iterations.append(0)
            return v
        r = rhs - self.apply(v)
        z = self._precondition(r)
        p = z.copy()
        rz = float(np.sum(r * z))
        for iteration in range(self.max_iterations + 1):
            if float(np.linalg.norm(r)) <= self.tolerance * norm:
                self.iterations.append(iteration)
                return v
            q = self.apply(p)
            alpha = rz / float(np.sum(p * q))
            v += alpha * p
            r -= alpha * q
            z = self._precondition(r)
            rz_new = float(np.sum(r * z))
            p = z + (rz_new / rz) * p
            rz = rz_new
        raise BundleSystemError(
            f"the bundles' contact system did not converge in {self.max_iterations} "
            f"conjugate-gradient iterations (relative residual "
            f"{float(np.linalg.norm(r)) / norm:.3g} > tolerance {self.tolerance:g}; "
            f"solver {self.solver!r})"
        )

    def velocities(self, rhs: NDArray[np.float64], tension: bool = True) -> NDArray[np.float64]:
        """``(D + K + L)^-1 (rhs + T)`` (N, 3) m/s; without contacts the chain solve
        (:func:`~smcsim.bundles.chains.solve_chains`) itself."""
        if self.contacts is None:
            if not tension:
                return self._chains.solve(rhs)
            return solve_chains(self.offsets, self.nodes, self._diagonal, rhs,
                                self.rest_length, self.axial_stiffness, self.dt)  # fmt: skip
        if tension:
            rhs = rhs + truss_forces(self.offsets, self.nodes, self.rest_length,
                                     self.axial_stiffness)  # fmt: skip
        return self.solve(rhs)
