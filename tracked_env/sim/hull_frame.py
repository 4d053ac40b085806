"""Small frame helpers shared by the phases: rotation from the quaternion, body -> world points, and a world
force at a body point added to the hull's force (world) and torque (body)."""
from tracked_env.jit import njit_inline
from tracked_env.sim.layout import W


@njit_inline
def quat_to_rot(q, R):
    """``R`` (3, 3) body->world rotation of the unit quaternion ``q`` (w, x, y, z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    R[0, 0] = 1 - 2 * (y * y + z * z)
    R[0, 1] = 2 * (x * y - w * z)
    R[0, 2] = 2 * (x * z + w * y)
    R[1, 0] = 2 * (x * y + w * z)
    R[1, 1] = 1 - 2 * (x * x + z * z)
    R[1, 2] = 2 * (y * z - w * x)
    R[2, 0] = 2 * (x * z - w * y)
    R[2, 1] = 2 * (y * z + w * x)
    R[2, 2] = 1 - 2 * (x * x + y * y)


@njit_inline
def to_world(R, pos, X, Y, Z):
    """World position (x, y, z) [m] of the body point (X, Y, Z) [m] of a hull at ``pos`` with rotation ``R``."""
    return (pos[0] + R[0, 0] * X + R[0, 1] * Y + R[0, 2] * Z,
            pos[1] + R[1, 0] * X + R[1, 1] * Y + R[1, 2] * Z,
            pos[2] + R[2, 0] * X + R[2, 1] * Y + R[2, 2] * Z)


@njit_inline
def add_hull_force(wk, R, rx, ry, rz, fx, fy, fz):
    """Add a world force (fx, fy, fz) [N] acting at the body point r [m] to the hull force ``Fh`` (world)
    and torque ``Th`` (body) [N m] of the work buffer ``wk``."""
    wk[W.Fh] += fx
    wk[W.Fh + 1] += fy
    wk[W.Fh + 2] += fz
    bx = R[0, 0] * fx + R[1, 0] * fy + R[2, 0] * fz
    by = R[0, 1] * fx + R[1, 1] * fy + R[2, 1] * fz
    bz = R[0, 2] * fx + R[1, 2] * fy + R[2, 2] * fz
    wk[W.Th] += ry * bz - rz * by
    wk[W.Th + 1] += rz * bx - rx * bz
    wk[W.Th + 2] += rx * by - ry * bx


@njit_inline
def add_hull_force_hull_xz(wk, R, rx, ry, rz, gx, gz):
    """``add_hull_force`` of a force given in the hull's x-z plane (gx, gz) [N]."""
    add_hull_force(wk, R, rx, ry, rz, R[0, 0] * gx + R[0, 2] * gz, R[1, 0] * gx + R[1, 2] * gz,
                   R[2, 0] * gx + R[2, 2] * gz)
