"""The natural-coordinate multibody model of the leg and foot (thesis section 4.5).

Coordinates q (63 = 3 x 21): the points P1..P9 then the unit vectors v1..v12, each as x, y, z
in the lab frame (m, or dimensionless for unit vectors). Six bodies, each a *basic rigid body*
(two points, two non-coplanar unit vectors; v10-v12 complete bodies 2, 3 and 6, MODEL-NOTES 3):

====  ===========  ======================  =====================================
body  name         basic structure          role
====  ===========  ======================  =====================================
1     toes         P2, P1, v1, v9          distal of the MTP revolute
2     midfoot_a    P4, P3, v2, v10         mid/fore-foot half carrying the MTP axis
3     midfoot_b    P4, P3, v3, v11         mid/fore-foot half carrying the midtarsal vertical axis
4     rearfoot     P6, P5, v4, v5 (+P7)    P7 fixed in the body by a linear combination
5     leg_a        P8, P9, v7, v8          driven at the knee (P9, v7, v8)
6     leg_b        P8, P9, v6, v12         carries the talocrural axis
====  ===========  ======================  =====================================

Equations (67 rows, rank 63, so 13 degrees of freedom once the 16 driver rows are removed):
47 independent scleronomic rows, 16 driver rows (7 joint angles + knee point 3 + knee vectors
6), then 4 rows that are redundant by construction and kept last:

* |v2|² = 1 is implied by v1 ≡ v2 and |v1|² = 1 (the dependent row MODEL-NOTES names);
* |v7|² = 1, |v8|² = 1 and v7·v8 = 0 are implied by the knee-vector drivers, which prescribe
  all six components of the orthonormal v7, v8 (3 equations for 3 rotational DOF too many).

The solver works on the first 63 rows (square, full rank: LU), which is one exact solution of
the full redundant system. Every reported physical quantity (joint torques, reaction forces,
knee wrench) is the same as with the minimum-norm multipliers of all 67 rows (SVD least
squares; a test computes them and checks it): the redundant rows only re-split workless
internal multipliers.

Joint-angle drivers are true joint coordinates (MODEL-NOTES 2, 4, 13): each is the rotation
angle phi about the joint axis a from a unit vector u of the proximal body to a vector w of the
distal body, both normal to a, written as

    Phi = sin(theta) * F_cos(q) - cos(theta) * F_sin(q) = c * sin(theta - phi),

with F_cos = c cos(phi), F_sin = c sin(phi) polynomial in q (dot and triple products) and c a
constant. The row stays well conditioned at every angle and its multiplier times c is the
torque about the joint axis. Every driver depends only on unit vectors and on point differences
inside one body, so it loads each body with a pure couple: the joint reaction forces are those
the joint constraints carry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from .anthropometry import Anthropometry
from .conventions import DOF_CONVENTIONS, DOF_NAMES, REACTION_JOINTS, REACTION_PROXIMAL_FRAME, side_sign
from .kernels import geometry, packed, rows as row_kernels
from .kernels.rows import ConstraintTables, DriverTables, ReactionTables, TreeTables

Array = NDArray[np.float64]

POINTS: Final[tuple[str, ...]] = ("P1", "P2", "P3", "P4", "P5", "P6", "P7", "P8", "P9")
VECTORS: Final[tuple[str, ...]] = ("v1", "v2", "v3", "v4", "v5", "v6", "v7", "v8", "v9", "v10", "v11", "v12")
SLOTS: Final[tuple[str, ...]] = POINTS + VECTORS
N_SLOTS: Final[int] = len(SLOTS)
N_COORDINATES: Final[int] = 3 * N_SLOTS
_ZERO: Final[int] = N_SLOTS  # an extra all-zero slot: E = Q[a] - Q[_ZERO] is Q[a]
_S = {name: i for i, name in enumerate(SLOTS)}

BODY_STRUCTURE: Final[dict[str, tuple[str, str, str, str]]] = {
    "toes": ("P2", "P1", "v1", "v9"),
    "midfoot_a": ("P4", "P3", "v2", "v10"),
    "midfoot_b": ("P4", "P3", "v3", "v11"),
    "rearfoot": ("P6", "P5", "v4", "v5"),
    "leg_a": ("P8", "P9", "v7", "v8"),
    "leg_b": ("P8", "P9", "v6", "v12"),
}
"""(r_i, r_j, u, v) of each body: its frame is spanned by r_j - r_i, u and v."""

FRAME_STRUCTURE: Final[dict[str, tuple[str, str, str, str]]] = {
    **BODY_STRUCTURE,
    "talus": ("P8", "P7", "v5", "v6"),
}
"""Bodies plus the massless talus link (frame from P7 - P8, v5, v6)."""

FRAME_NAMES: Final[tuple[str, ...]] = tuple(FRAME_STRUCTURE)

LOADABLE_BODIES: Final[dict[str, str]] = {"toes": "toes", "midfoot": "midfoot_a", "rearfoot": "rearfoot"}
"""Sole regions that can carry a ground reaction force -> body that receives it. The
mid/fore-foot load goes to half A, the half that carries the metatarsal heads."""

N_DOF: Final[int] = 13
N_ANGLE_DRIVERS: Final[int] = 7


@dataclass(frozen=True)
class RowInfo:
    """What one equation row is."""

    name: str
    kind: str  # "rigid", "joint", "driver", "redundant"


class _Builder:
    """Collects equation rows as sums of dot/triple products of linear vector expressions."""

    def __init__(self, ref: dict[str, Array]) -> None:
        self.ref = ref
        self.exprs: list[tuple[int, int]] = []
        self.dots: list[tuple[int, int, int, float, int]] = []  # row, ei, ej, coef, factor
        self.tris: list[tuple[int, int, int, int, float, int]] = []
        self.linear: list[tuple[int, int, float]] = []  # row, slot, coef (x I3)
        self.const: list[float] = []
        self.rows: list[RowInfo] = []
        self.knee_target_rows: list[int] = []

    def expr(self, a: str, b: str | None = None) -> int:
        key = (_S[a], _S[b] if b is not None else _ZERO)
        if key not in self.exprs:
            self.exprs.append(key)
        return self.exprs.index(key)

    def value(self, e: int) -> Array:
        a, b = self.exprs[e]
        va = self.ref[SLOTS[a]]
        return va - (self.ref[SLOTS[b]] if b != _ZERO else 0.0)

    def new_row(self, name: str, kind: str, const: float = 0.0) -> int:
        self.rows.append(RowInfo(name, kind))
        self.const.append(const)
        return len(self.rows) - 1

    def dot_row(self, name: str, kind: str, x: tuple[str, ...], y: tuple[str, ...]) -> None:
        """Row x·y - (x·y at the reference pose) = 0."""
        ex, ey = self.expr(*x), self.expr(*y)
        row = self.new_row(name, kind, -float(self.value(ex) @ self.value(ey)))
        self.dots.append((row, ex, ey, 1.0, 0))

    def linear_rows(self, name: str, kind: str, terms: list[tuple[str, float]]) -> list[int]:
        rows = []
        for axis in "xyz":
            row = self.new_row(f"{name}.{axis}", kind)
            rows.append(row)
            for slot, coef in terms:
                self.linear.append((row, _S[slot], coef))
        return rows


class LegFootModel:
    """The model of one subject: fixed structure, constant mass matrix, built once.

    ``gravity_m_s2`` is the lab's gravity vector (default Z-up lab: (0, 0, -9.81)).
    """

    def __init__(self, anthropometry: Anthropometry, *,
                 gravity_m_s2: tuple[float, float, float] = (0.0, 0.0, -9.81)) -> None:
        self.anthropometry = anthropometry
        self.side = anthropometry.subject.side
        self.side_sign = side_sign(self.side)
        self.gravity = np.asarray(gravity_m_s2, dtype=float)
        ref = {**anthropometry.points, **anthropometry.vectors}
        self.reference_slots = ref
        self.q_reference = np.concatenate([ref[s] for s in SLOTS])
        self._build_equations(ref)
        self._build_mass(anthropometry)
        self._build_frames(ref)
        self._build_kinematic_tree(ref)
        conv = np.array([c.axis_sign for c in DOF_CONVENTIONS], dtype=float)
        self.anatomical_sign = self.side_sign * conv
        """anatomical angle = anatomical_sign * (phi - phi0); moment = -anatomical_sign * torque."""
        self.driver_offsets = self.driver_angles_raw(self.q_reference)
        """phi0: the driver angles of the reference pose (rad)."""
        self.driver_tables = DriverTables(self.driver_offsets, self.anatomical_sign)
        """Joint angle -> driver angle, theta = offsets + sign * angle (``kernels.rows.frame_factors``)."""
        self._driver_args = packed(self.driver_tables)
        self.solve_args = (self._driver_args, self._tree_args, self._constraint_args, self._reaction_args,
                           _csr(self.mass_matrix), self.gravity_force, self.driver_scale,
                           np.asarray(self.rows_angle_drivers, dtype=np.intp),
                           _csr(self.jacobian_pattern[:self.n_independent].astype(float))[:2])
        """Everything ``kernels.solve.frame`` needs of the model, packed once."""

    # ------------------------------------------------------------------ structure
    def _build_equations(self, ref: dict[str, Array]) -> None:
        b = _Builder(ref)
        redundant: list[tuple[str, tuple[str], tuple[str]]] = []
        for body, (ri, rj, u, v) in BODY_STRUCTURE.items():
            seg = (rj, ri)
            if body not in ("midfoot_b", "leg_b"):  # those share r_i, r_j with the A halves
                b.dot_row(f"{body}.length", "rigid", seg, seg)
            for name, x, y in ((f"{body}.unit_u", (u,), (u,)), (f"{body}.unit_v", (v,), (v,)),
                               (f"{body}.angle_uv", (u,), (v,))):
                if (body == "midfoot_a" and x == ("v2",) and y == ("v2",)) or body == "leg_a":
                    redundant.append((name, x, y))
                    continue
                b.dot_row(name, "rigid", x, y)
            b.dot_row(f"{body}.angle_ru", "rigid", seg, (u,))
            b.dot_row(f"{body}.angle_rv", "rigid", seg, (v,))
        # P7 fixed in the rear-foot: P7 = P6 + c1 (P5 - P6) + c2 v4 + c3 v5
        p7_basis = np.column_stack([ref["P5"] - ref["P6"], ref["v4"], ref["v5"]])
        c = np.linalg.solve(p7_basis, ref["P7"] - ref["P6"])
        b.linear_rows("rearfoot.P7_in_body", "rigid",
                      [("P7", 1.0), ("P6", -(1.0 - c[0])), ("P5", -c[0]), ("v4", -c[1]), ("v5", -c[2])])
        # explicit joints
        self.rows_mtp_point = b.linear_rows("mtp.point", "joint", [("P2", 1.0), ("P3", -1.0)])
        b.linear_rows("mtp.axis", "joint", [("v1", 1.0), ("v2", -1.0)])
        self.rows_midtarsal_point = b.linear_rows("midtarsal.point", "joint", [("P4", 1.0), ("P5", -1.0)])
        b.dot_row("midtarsal.universal", "joint", ("v3",), ("v4",))
        link = ("P7", "P8")
        start = len(b.rows)
        b.dot_row("talus.length", "joint", link, link)
        b.dot_row("talus.axes_angle", "joint", ("v5",), ("v6",))
        b.dot_row("talus.link_talocalcaneal", "joint", link, ("v5",))
        b.dot_row("talus.link_talocrural", "joint", link, ("v6",))
        self.rows_talus_link = list(range(start, start + 4))
        self.n_scleronomic_independent = len(b.rows)

        # angle drivers: Phi = S * F_cos - C * F_sin; factor index 1+k -> S_k, 8+k -> -C_k
        l34 = float(np.linalg.norm(ref["P3"] - ref["P4"]))
        l56 = float(np.linalg.norm(ref["P5"] - ref["P6"]))
        l89 = float(np.linalg.norm(ref["P9"] - ref["P8"]))
        c56 = float(ref["v5"] @ ref["v6"])
        c45 = float(ref["v4"] @ ref["v5"])
        n56 = math.sqrt(1.0 - c56 * c56)
        n45 = math.sqrt(1.0 - c45 * c45)
        e = b.expr
        # (cos dots, sin triples, scale), or ("tri", cos triples, sin dots, scale)
        spec: dict[str, tuple[Any, ...]] = {
            "mtp_flexion": ([(1.0, e("v10"), e("v9"))], [(1.0, e("v10"), e("v9"), e("v1"))], 1.0),
            "midtarsal_flexion": ([(1.0, e("P5", "P6"), e("v3"))], [(1.0, e("P5", "P6"), e("v3"), e("v4"))], l56),
            "midtarsal_abduction": ([(1.0, e("v4"), e("P3", "P4"))], [(1.0, e("v4"), e("P3", "P4"), e("v3"))], l34),
            "midfoot_rotation": ([(l34, e("v3"), e("v10"))], [(1.0, e("v3"), e("v10"), e("P3", "P4"))], l34),
            "talocrural_flexion": ("tri", [(1.0, e("v12"), e("v6"), e("v5"))], [(1.0, e("v12"), e("v5"))], n56),
            "talocalcaneal_inversion": ([(c56, e("v5"), e("v4")), (-1.0, e("v6"), e("v4"))],
                                        [(1.0, e("v6"), e("v5"), e("v4"))], n56 * n45),
            "leg_rotation": ([(l89, e("v7"), e("v12"))], [(1.0, e("v7"), e("v12"), e("P8", "P9"))], l89),
        }
        self.rows_angle_drivers = []
        for k, name in enumerate(DOF_NAMES):
            s = spec[name]
            row = b.new_row(f"driver.{name}", "driver")
            self.rows_angle_drivers.append(row)
            if s[0] == "tri":  # F_cos is a triple product, F_sin a dot product
                _, cos_tris, sin_dots, scale = s
                for coef, i, j, m in cos_tris:
                    b.tris.append((row, i, j, m, coef, 1 + k))
                for coef, i, j in sin_dots:
                    b.dots.append((row, i, j, coef, 8 + k))
            else:
                cos_dots, sin_tris, scale = s
                for coef, i, j in cos_dots:
                    b.dots.append((row, i, j, coef, 1 + k))
                for coef, i, j, m in sin_tris:
                    b.tris.append((row, i, j, m, coef, 8 + k))
        self.rows_knee_point = b.linear_rows("driver.knee_point", "driver", [("P9", 1.0)])
        self.rows_knee_x = b.linear_rows("driver.knee_x", "driver", [("v7", 1.0)])
        self.rows_knee_y = b.linear_rows("driver.knee_y", "driver", [("v8", 1.0)])
        self.n_independent = len(b.rows)
        for name, x, y in redundant:
            b.dot_row(name, "redundant", x, y)
        self.n_equations = len(b.rows)
        self.rows = tuple(b.rows)
        assert self.n_independent == N_COORDINATES, self.n_independent

        ne = self.n_equations
        self.expr_a = np.array([a for a, _ in b.exprs], dtype=np.intp)
        self.expr_b = np.array([bb for _, bb in b.exprs], dtype=np.intp)
        d = np.array(b.dots, dtype=float)
        t = np.array(b.tris, dtype=float)
        self.dot_row = d[:, 0].astype(np.intp)
        self.dot_i = d[:, 1].astype(np.intp)
        self.dot_j = d[:, 2].astype(np.intp)
        self.dot_coef = d[:, 3].copy()
        self.dot_factor = d[:, 4].astype(np.intp)
        self.tri_row = t[:, 0].astype(np.intp)
        self.tri_i = t[:, 1].astype(np.intp)
        self.tri_j = t[:, 2].astype(np.intp)
        self.tri_l = t[:, 3].astype(np.intp)
        self.tri_coef = t[:, 4].copy()
        self.tri_factor = t[:, 5].astype(np.intp)
        self.const = np.array(b.const)
        lin = np.zeros((ne, N_COORDINATES))
        for row, slot, coef in b.linear:
            axis = b.rows[row].name[-1]
            col = 3 * slot + "xyz".index(axis)
            lin[row, col] += coef
        self.linear = lin
        self.rows_knee = np.array(self.rows_knee_point + self.rows_knee_x + self.rows_knee_y, dtype=np.intp)

        lin_rows, lin_cols = np.nonzero(lin)
        self.constraint_tables = ConstraintTables(
            expr=np.ascontiguousarray(np.column_stack([self.expr_a, self.expr_b]), dtype=np.intp),
            dot_terms=np.ascontiguousarray(np.column_stack([self.dot_row, self.dot_i, self.dot_j, self.dot_factor]),
                                           dtype=np.intp),
            dot_coef=self.dot_coef,
            tri_terms=np.ascontiguousarray(np.column_stack([self.tri_row, self.tri_i, self.tri_j, self.tri_l,
                                                            self.tri_factor]), dtype=np.intp),
            tri_coef=self.tri_coef,
            lin_terms=np.ascontiguousarray(np.column_stack([lin_rows, lin_cols]), dtype=np.intp),
            lin_coef=lin[lin_rows, lin_cols].copy(),
            const=self.const,
            knee_rows=self.rows_knee,
        )
        """The row structure the compiled row kernels take (``kernels.rows``)."""
        self._constraint_args = packed(self.constraint_tables)  # the form per-frame callers pass
        self.jacobian_pattern = _jacobian_pattern(self.constraint_tables, self.n_equations)
        """(n_equations, 63) bool: where Phi_q can be nonzero (every entry ``kernels.rows.position``
        writes), the same at every configuration: the fixed pattern of the frame's static LU."""
        # F_cos / F_sin of each angle driver as linear maps of the term values
        def split(factor: np.ndarray, coef: np.ndarray, offset: int) -> np.ndarray:
            m = np.zeros((len(factor), N_ANGLE_DRIVERS))
            for col, f in enumerate(factor):
                if offset <= f < offset + N_ANGLE_DRIVERS:
                    m[col, f - offset] = coef[col]
            return m
        self._cos_from_dots = split(self.dot_factor, self.dot_coef, 1)
        self._cos_from_tris = split(self.tri_factor, self.tri_coef, 1)
        self._sin_from_dots = split(self.dot_factor, self.dot_coef, 8)
        self._sin_from_tris = split(self.tri_factor, self.tri_coef, 8)
        # c = |(F_cos, F_sin)| at the reference pose: the constant of c·sin(theta - phi). It
        # equals |u_p||w_p||a| for the projections of u, w normal to a, which the constraints
        # keep constant (for orthogonal u, a it is the product of the lengths given above).
        ref_vectors = self.vector_expressions(self.q_reference)
        dots = np.einsum("...i,...i->...", ref_vectors[self.dot_i], ref_vectors[self.dot_j])
        tris = _triple(ref_vectors[self.tri_i], ref_vectors[self.tri_j], ref_vectors[self.tri_l])
        self.driver_scale = np.hypot(dots @ self._cos_from_dots + tris @ self._cos_from_tris,
                                     dots @ self._sin_from_dots + tris @ self._sin_from_tris)

    def _build_mass(self, anth: Anthropometry) -> None:
        m_global = np.zeros((N_COORDINATES, N_COORDINATES))
        g_global = np.zeros(N_COORDINATES)
        t = np.array([[1.0, -1.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
        self.body_mass = {}
        self.body_com_coeffs = {}
        self.body_mass_matrices: dict[str, Array] = {}
        """Each body's constant 12 x 12 mass matrix (eq. 4.45) on its (r_i, r_j, u, v)."""
        for body in anth.bodies:
            ri, rj, u, v = BODY_STRUCTURE[body.name]
            p = anth.points
            vec = anth.vectors
            x = np.column_stack([p[rj] - p[ri], vec[u], vec[v]])
            xinv = np.linalg.inv(x)
            d = body.com_m - p[ri]
            inertia = body.inertia_tensor()
            second = body.mass_kg * np.outer(d, d) + 0.5 * np.trace(inertia) * np.eye(3) - inertia
            a = xinv @ d
            z = xinv @ second @ xinv.T
            block = np.zeros((4, 4))
            block[0, 0] = body.mass_kg
            block[0, 1:] = block[1:, 0] = body.mass_kg * a
            block[1:, 1:] = z
            mbar = t @ block @ t.T
            slots = [_S[ri], _S[rj], _S[u], _S[v]]
            cols = np.concatenate([np.arange(3 * s, 3 * s + 3) for s in slots])
            block12 = np.kron(mbar, np.eye(3))
            self.body_mass_matrices[body.name] = block12
            m_global[np.ix_(cols, cols)] += block12
            weights = np.array([1.0 - a[0], a[0], a[1], a[2]])
            for w, s in zip(weights, slots):
                g_global[3 * s:3 * s + 3] += w * body.mass_kg * self.gravity
            self.body_mass[body.name] = body.mass_kg
            self.body_com_coeffs[body.name] = weights
        self.mass_matrix = m_global
        """Constant global mass matrix (63 x 63), kg."""
        self.gravity_force = g_global
        """Generalized gravity forces (63), N."""
        self.total_mass = float(sum(self.body_mass.values()))
        names = list(BODY_STRUCTURE)
        self.com_matrix = np.zeros((len(names), 3, N_COORDINATES))
        """Maps q (or its derivatives) to each body's centre of mass (bodies x 3 x 63)."""
        for k, name in enumerate(names):
            ri, rj, u, v = BODY_STRUCTURE[name]
            for w, point in zip(self.body_com_coeffs[name], (ri, rj, u, v)):
                self.com_matrix[k, :, 3 * _S[point]:3 * _S[point] + 3] += w * np.eye(3)
        self.body_masses = np.array([self.body_mass[n] for n in names])

    def _build_frames(self, ref: dict[str, Array]) -> None:
        self._frame_slots = np.array([[_S[s] for s in FRAME_STRUCTURE[f]] for f in FRAME_NAMES], dtype=np.intp)
        xref = []
        for f in FRAME_NAMES:
            ri, rj, u, v = FRAME_STRUCTURE[f]
            xref.append(np.column_stack([ref[rj] - ref[ri], ref[u], ref[v]]))
        self._frame_xref_inv = np.linalg.inv(np.array(xref))
        proximal = [FRAME_NAMES.index(REACTION_PROXIMAL_FRAME[j]) for j in REACTION_JOINTS]
        self.reaction_tables = ReactionTables(
            rows_mtp=np.array(self.rows_mtp_point, dtype=np.intp),
            rows_midtarsal=np.array(self.rows_midtarsal_point, dtype=np.intp),
            rows_link=np.array(self.rows_talus_link, dtype=np.intp),
            rows_knee_point=np.array(self.rows_knee_point, dtype=np.intp),
            rows_knee_x=np.array(self.rows_knee_x, dtype=np.intp),
            rows_knee_y=np.array(self.rows_knee_y, dtype=np.intp),
            link_slots=np.array([_S[s] for s in ("P7", "P8", "v5", "v6", "v7", "v8")], dtype=np.intp),
            proximal_slots=np.ascontiguousarray(self._frame_slots[proximal]),
            proximal_xref_inv=np.ascontiguousarray(self._frame_xref_inv[proximal]),
        )
        """Rows and slots of the reaction forces and the knee wrench (``kernels.rows.reactions``)."""
        self._reaction_args = packed(self.reaction_tables)

    def _build_kinematic_tree(self, ref: dict[str, Array]) -> None:
        def unit(a: Array) -> Array:
            return a / np.linalg.norm(a)
        # (dof index, axis, point on axis) in the reference pose, from the leg down
        self._tree = (
            (6, unit(ref["P8"] - ref["P9"]), ref["P8"]),   # leg_b relative to leg_a
            (4, ref["v6"], ref["P8"]),                      # talus relative to leg_b
            (5, ref["v5"], ref["P7"]),                      # rearfoot relative to talus
            (1, ref["v4"], ref["P5"]),                      # cross relative to rearfoot
            (2, ref["v3"], ref["P4"]),                      # midfoot_b relative to cross
            (3, unit(ref["P3"] - ref["P4"]), ref["P4"]),    # midfoot_a relative to midfoot_b
            (0, ref["v1"], ref["P3"]),                      # toes relative to midfoot_a
        )
        self._tree_frames = ("leg_b", "talus", "rearfoot", "cross", "midfoot_b", "midfoot_a", "toes")
        self._slot_owner = {
            "P1": "toes", "P2": "toes", "v1": "toes", "v9": "toes",
            "P3": "midfoot_a", "P4": "midfoot_a", "v2": "midfoot_a", "v10": "midfoot_a",
            "v3": "midfoot_b", "v11": "midfoot_b",
            "P5": "rearfoot", "P6": "rearfoot", "P7": "rearfoot", "v4": "rearfoot", "v5": "rearfoot",
            "P8": "leg_a", "P9": "leg_a", "v7": "leg_a", "v8": "leg_a",
            "v6": "leg_b", "v12": "leg_b",
        }
        x = np.column_stack([ref["v7"], ref["v8"], np.cross(ref["v7"], ref["v8"])])
        self._knee_xref_inv = np.linalg.inv(x)
        frame_order = ("leg_a",) + self._tree_frames
        self.tree_tables = TreeTables(
            knee_xref_inv=self._knee_xref_inv, p9_ref=ref["P9"].copy(),
            axis=np.array([a for _, a, _ in self._tree]), point=np.array([p for _, _, p in self._tree]),
            dof=np.array([k for k, _, _ in self._tree], dtype=np.intp),
            slot_frame=np.array([frame_order.index(self._slot_owner[s]) for s in SLOTS], dtype=np.intp),
            q_ref=self.q_reference.copy(),
        )
        """The kinematic tree of the closed-form forward kinematics (``kernels.rows.forward_kinematics``)."""
        self._tree_args = packed(self.tree_tables)

    # ------------------------------------------------------------------ evaluation
    def vector_expressions(self, q: Array) -> Array:
        """The linear vector expressions (..., n_expr, 3) used by the equation rows."""
        qs = np.zeros(q.shape[:-1] + (N_SLOTS + 1, 3))
        qs[..., :N_SLOTS, :] = q.reshape(q.shape[:-1] + (N_SLOTS, 3))
        return qs[..., self.expr_a, :] - qs[..., self.expr_b, :]

    def driver_angles_raw(self, q: Array) -> Array:
        """phi (..., 7): the driver angles of a configuration, rad (before offsets and signs)."""
        q = np.asarray(q, dtype=float)
        if q.ndim > 1:
            flat = np.ascontiguousarray(q.reshape(-1, N_COORDINATES))
            res = np.empty((flat.shape[0], N_ANGLE_DRIVERS))
            row_kernels.driver_angles_batch(flat, self._constraint_args, res)
            return res.reshape(q.shape[:-1] + (N_ANGLE_DRIVERS,))
        out = np.empty(N_ANGLE_DRIVERS)
        row_kernels.driver_angles(q, self._constraint_args, out)
        return out

    def joint_angles(self, q: Array) -> Array:
        """Anatomical joint angles (..., 7) of a configuration, rad (conventions table)."""
        d = self.driver_angles_raw(q) - self.driver_offsets
        return self.anatomical_sign * np.arctan2(np.sin(d), np.cos(d))

    def body_frames(self, q: Array) -> Array:
        """Rotation matrices (..., 7, 3, 3) of the bodies and the talus (``FRAME_NAMES``):
        columns are the body axes in the lab frame (identity in the reference pose)."""
        qs = q.reshape(q.shape[:-1] + (N_SLOTS, 3))
        s = self._frame_slots
        x = np.stack([qs[..., s[:, 1], :] - qs[..., s[:, 0], :], qs[..., s[:, 2], :], qs[..., s[:, 3], :]], axis=-1)
        return x @ self._frame_xref_inv

    def frame_quaternions(self, q: Array) -> Array:
        """Unit quaternions (7, 4), x, y, z, w with w >= 0, of the frames of :meth:`body_frames`
        for one configuration q (63) (compiled: for the per-frame segment poses)."""
        out = np.empty((len(self._frame_slots), 4))
        geometry.quaternions_xyzw(np.ascontiguousarray(self.body_frames(np.asarray(q, dtype=float))), out)
        return out

    def com_positions(self, q: Array) -> Array:
        """Centres of mass (..., 6, 3) of the bodies in ``BODY_STRUCTURE`` order, m."""
        return np.einsum("bij,...j->...bi", self.com_matrix, q)

    def forward_kinematics(self, angles: Array, knee_point: Array, knee_x: Array, knee_y: Array) -> Array:
        """Closed-form configuration q (63) from anatomical joint angles (7, rad) and the knee
        pose (point m, orthonormal x and y unit vectors), by rotating the reference pose joint
        by joint from the knee down. The first guess of the position analysis."""
        angles = np.asarray(angles, dtype=float)
        if angles.ndim > 1:
            return np.array([self.forward_kinematics(a, p, x, y) for a, p, x, y in
                             zip(angles, np.asarray(knee_point), np.asarray(knee_x), np.asarray(knee_y))])
        out = np.empty(N_COORDINATES)
        row_kernels.forward_kinematics(self.anatomical_sign * angles, np.ascontiguousarray(knee_point, dtype=float),
                                       np.ascontiguousarray(knee_x, dtype=float),
                                       np.ascontiguousarray(knee_y, dtype=float), self._tree_args, out)
        return out

    def describe(self) -> dict[str, Any]:
        """Counts that state the structure and its redundancy."""
        return {
            "coordinates": N_COORDINATES,
            "bodies": len(BODY_STRUCTURE),
            "scleronomic_rows": self.n_scleronomic_independent + (self.n_equations - self.n_independent),
            "driver_rows": self.n_independent - self.n_scleronomic_independent,
            "equations": self.n_equations,
            "independent_equations": self.n_independent,
            "redundant_rows": [r.name for r in self.rows[self.n_independent:]],
            "degrees_of_freedom": N_DOF,
        }


def _cross(a: Array, b: Array) -> Array:
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def _triple(x: Array, y: Array, z: Array) -> Array:
    return np.einsum("...i,...i->...", x, _cross(y, z))


def _jacobian_pattern(t: ConstraintTables, n_rows: int) -> NDArray[np.bool_]:
    """The structural nonzeros of Phi_q: the coordinates of each linear term and of the
    expressions of each dot and triple term of a row (``kernels.rows.position``)."""
    pattern = np.zeros((n_rows, N_COORDINATES), dtype=bool)
    pattern[t.lin_terms[:, 0], t.lin_terms[:, 1]] = True
    slots = t.expr.shape[1]
    for terms, n_expr in ((t.dot_terms, 2), (t.tri_terms, 3)):
        for term in terms:
            for e in term[1:1 + n_expr]:
                for s in t.expr[e, :slots]:
                    if 3 * s < N_COORDINATES:  # slot 21 is the zero slot
                        pattern[term[0], 3 * s:3 * s + 3] = True
    return pattern


def _csr(a: Array) -> tuple[NDArray[np.intp], NDArray[np.intp], Array]:
    """(indptr, indices, values) of the nonzeros of a 2-D array by rows."""
    rows, cols = np.nonzero(a)
    indptr = np.searchsorted(rows, np.arange(a.shape[0] + 1)).astype(np.intp)
    return indptr, cols.astype(np.intp), np.ascontiguousarray(a[rows, cols], dtype=float)
