"""Plane geometry of the contact tests (spec section 4), in the kernel's precision."""
from types import SimpleNamespace

import taichi as ti


def build_geometry(real):
    @ti.func
    def length(v):
        """|v| in the kernel's precision (Vector.norm() adds a default-precision epsilon)."""
        return ti.sqrt(v.dot(v))

    @ti.func
    def cross(u, w):
        return u[0] * w[1] - u[1] * w[0]

    @ti.func
    def segments_intersect(a1, b1, a2, b2, parallel_threshold):
        """Whether sides a1->b1 and a2->b2 cross, endpoints included; near-parallel sides
        (|det| below the threshold) never do (section 4, segment intersection)."""
        d1 = b1 - a1
        d2 = b2 - a2
        det = d2[0] * d1[1] - d1[0] * d2[1]
        hit = False
        if ti.abs(det) >= parallel_threshold:
            dx = a2[0] - a1[0]
            dy = a2[1] - a1[1]
            t = (d2[0] * dy - d2[1] * dx) / det
            s = (d1[0] * dy - d1[1] * dx) / det
            hit = t >= 0 and t <= 1 and s >= 0 and s <= 1
        return hit

    @ti.func
    def point_in_quad(pp, tl, tr, br, bl):
        """EvoGym's inside test: two triangles split along TL-BR, boundary inside (section 4,
        quad test; a point on the infinite TL-BR line also counts)."""
        u_tl = tl - pp
        u_tr = tr - pp
        u_br = br - pp
        u_bl = bl - pp
        alpha = cross(u_tl, u_tr)
        beta = cross(u_tr, u_br)
        gamma = cross(u_br, u_tl)
        delta = cross(u_tl, u_bl)
        eps = cross(u_bl, u_br)
        return (gamma * alpha >= 0 and gamma * beta >= 0) or (gamma * delta >= 0 and gamma * eps >= 0)

    @ti.func
    def boxes_meet(u, w):
        """Boxes (x0, x1, y0, y1) overlap; touching counts (section 4, broad phase)."""
        return u[0] <= w[1] and w[0] <= u[1] and u[2] <= w[3] and w[2] <= u[3]

    return SimpleNamespace(length=length, cross=cross, segments_intersect=segments_intersect,
                           point_in_quad=point_in_quad, boxes_meet=boxes_meet)
