"""Small 3-D geometry kernels shared by the other kernel modules (scalars in, scalars out where
they are called per element, so they inline into the loops that call them).

The 3 x 3 products and the inverse are written out: numba's ``@`` and ``np.linalg.inv`` call
BLAS and LAPACK through scipy, whose import (``scipy.linalg``, about 0.18 s) a process would
otherwise pay on the first kernel that multiplies two matrices."""

from __future__ import annotations

import numpy as np
from legfoot_ros.core.kernels.compiled import kernel


@kernel
def cross(x0, x1, x2, y0, y1, y2):
    """x × y, componentwise."""
    return x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0


@kernel
def triple(a0, a1, a2, b0, b1, b2, c0, c1, c2):
    """a · (b × c)."""
    g0, g1, g2 = cross(b0, b1, b2, c0, c1, c2)
    return a0 * g0 + a1 * g1 + a2 * g2


@kernel
def rotate_about(axis, angle, out):
    """out (3, 3) = the rotation by ``angle`` (rad) about the unit ``axis`` (Rodrigues)."""
    k0, k1, k2 = axis[0], axis[1], axis[2]
    s = np.sin(angle)
    c = 1.0 - np.cos(angle)
    out[0, 0] = 1.0 - c * (k1 * k1 + k2 * k2)
    out[0, 1] = -s * k2 + c * k0 * k1
    out[0, 2] = s * k1 + c * k0 * k2
    out[1, 0] = s * k2 + c * k0 * k1
    out[1, 1] = 1.0 - c * (k0 * k0 + k2 * k2)
    out[1, 2] = -s * k0 + c * k1 * k2
    out[2, 0] = -s * k1 + c * k0 * k2
    out[2, 1] = s * k0 + c * k1 * k2
    out[2, 2] = 1.0 - c * (k0 * k0 + k1 * k1)


@kernel
def matmul3_into(a, b, out):
    """out (3, 3) = a @ b (out distinct from a and b)."""
    for r in range(3):
        for c in range(3):
            out[r, c] = a[r, 0] * b[0, c] + a[r, 1] * b[1, c] + a[r, 2] * b[2, c]


@kernel
def matmul3_bt_into(a, b, out):
    """out (3, 3) = a @ b.T (out distinct from a and b)."""
    for r in range(3):
        for c in range(3):
            out[r, c] = a[r, 0] * b[c, 0] + a[r, 1] * b[c, 1] + a[r, 2] * b[c, 2]


@kernel
def inv3_into(x, out):
    """out (3, 3) = x^-1 (the adjugate over the determinant; a singular x raises)."""
    c00 = x[1, 1] * x[2, 2] - x[1, 2] * x[2, 1]
    c01 = x[1, 2] * x[2, 0] - x[1, 0] * x[2, 2]
    c02 = x[1, 0] * x[2, 1] - x[1, 1] * x[2, 0]
    det = x[0, 0] * c00 + x[0, 1] * c01 + x[0, 2] * c02
    if det == 0.0:
        raise ZeroDivisionError("singular 3 x 3 matrix")
    inv = 1.0 / det
    out[0, 0] = c00 * inv
    out[1, 0] = c01 * inv
    out[2, 0] = c02 * inv
    out[0, 1] = (x[0, 2] * x[2, 1] - x[0, 1] * x[2, 2]) * inv
    out[1, 1] = (x[0, 0] * x[2, 2] - x[0, 2] * x[2, 0]) * inv
    out[2, 1] = (x[0, 1] * x[2, 0] - x[0, 0] * x[2, 1]) * inv
    out[0, 2] = (x[0, 1] * x[1, 2] - x[0, 2] * x[1, 1]) * inv
    out[1, 2] = (x[0, 2] * x[1, 0] - x[0, 0] * x[1, 2]) * inv
    out[2, 2] = (x[0, 0] * x[1, 1] - x[0, 1] * x[1, 0]) * inv


@kernel
def vee_into(m, out):
    """out (3,) = vee of the skew-symmetric part of m (3, 3)."""
    out[0] = 0.5 * (m[2, 1] - m[1, 2])
    out[1] = 0.5 * (m[0, 2] - m[2, 0])
    out[2] = 0.5 * (m[1, 0] - m[0, 1])


@kernel(error_model="numpy")
def frame_into(x0, x1, x2, h0, h1, h2, out):
    """``protocol._frame``: columns x = unit(x), y = unit(hint × x), z = x × y, into out (3, 3)."""
    nx = np.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    x0, x1, x2 = x0 / nx, x1 / nx, x2 / nx
    y0, y1, y2 = cross(h0, h1, h2, x0, x1, x2)
    ny = np.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    y0, y1, y2 = y0 / ny, y1 / ny, y2 / ny
    z0, z1, z2 = cross(x0, x1, x2, y0, y1, y2)
    out[0, 0], out[1, 0], out[2, 0] = x0, x1, x2
    out[0, 1], out[1, 1], out[2, 1] = y0, y1, y2
    out[0, 2], out[1, 2], out[2, 2] = z0, z1, z2


@kernel(error_model="numpy")
def projected_angle(u, w, a):
    """``drivers._angle`` of one frame: atan2(a·(u_p × w_p), u_p · w_p), projections normal to a."""
    na = np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    a0, a1, a2 = a[0] / na, a[1] / na, a[2] / na
    du = u[0] * a0 + u[1] * a1 + u[2] * a2
    dw = w[0] * a0 + w[1] * a1 + w[2] * a2
    u0, u1, u2 = u[0] - du * a0, u[1] - du * a1, u[2] - du * a2
    w0, w1, w2 = w[0] - dw * a0, w[1] - dw * a1, w[2] - dw * a2
    c0, c1, c2 = cross(u0, u1, u2, w0, w1, w2)
    return np.arctan2(a0 * c0 + a1 * c1 + a2 * c2, u0 * w0 + u1 * w1 + u2 * w2)


@kernel
def quaternions_xyzw(r, out):
    """Unit quaternions out (n, 4), x, y, z, w with w >= 0, of rotation matrices r (n, 3, 3), by
    Shepperd's method (the largest of 4w², 4x², 4y², 4z² from a square root, no division by a
    small number, near 180° included)."""
    for i in range(r.shape[0]):
        m = r[i]
        t = m[0, 0] + m[1, 1] + m[2, 2]
        if t >= m[0, 0] and t >= m[1, 1] and t >= m[2, 2]:
            s = 2.0 * np.sqrt(max(1.0 + t, 0.0))
            x, y, z, w = m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1], s * s / 4.0
        elif m[0, 0] >= m[1, 1] and m[0, 0] >= m[2, 2]:
            s = 2.0 * np.sqrt(max(1.0 + m[0, 0] - m[1, 1] - m[2, 2], 0.0))
            x, y, z, w = s * s / 4.0, m[0, 1] + m[1, 0], m[0, 2] + m[2, 0], m[2, 1] - m[1, 2]
        elif m[1, 1] >= m[2, 2]:
            s = 2.0 * np.sqrt(max(1.0 - m[0, 0] + m[1, 1] - m[2, 2], 0.0))
            x, y, z, w = m[0, 1] + m[1, 0], s * s / 4.0, m[1, 2] + m[2, 1], m[0, 2] - m[2, 0]
        else:
            s = 2.0 * np.sqrt(max(1.0 - m[0, 0] - m[1, 1] + m[2, 2], 0.0))
            x, y, z, w = m[0, 2] + m[2, 0], m[1, 2] + m[2, 1], s * s / 4.0, m[1, 0] - m[0, 1]
        norm = np.sqrt(x * x + y * y + z * z + w * w)
        if norm == 0.0:
            norm = 1.0
        if w < 0.0:
            norm = -norm
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = x / norm, y / norm, z / norm, w / norm
