"""Compiled geometry kernels of the fast engine: sonar segments and the robot's disk
against the axis-aligned rectangles of the map.

Every function is plain Python under ``@njit``; the fast engine calls them from
compiled code and ``func.py_func`` runs them in the interpreter.
"""

from __future__ import annotations

import math

from .compiled import njit

INF = math.inf
# Below this a direction component counts as zero (cos 90° is 6e-17, not 0).
TINY = 1e-12


@njit(cache=True, nogil=True)
def segment_hits_rect(ax, ay, dx, dy, length, x0, x1, y0, y1):
    """True when the segment from (ax, ay) along the unit vector (dx, dy), `length`
    long, meets the closed rectangle [x0, x1] × [y0, y1] (Liang–Barsky clipping)."""
    lo = 0.0
    hi = length
    if abs(dx) < TINY:
        if ax < x0 or ax > x1:
            return False
    else:
        u0 = (x0 - ax) / dx
        u1 = (x1 - ax) / dx
        if u0 > u1:
            u0, u1 = u1, u0
        lo = max(lo, u0)
        hi = min(hi, u1)
    if abs(dy) < TINY:
        if ay < y0 or ay > y1:
            return False
    else:
        u0 = (y0 - ay) / dy
        u1 = (y1 - ay) / dy
        if u0 > u1:
            u0, u1 = u1, u0
        lo = max(lo, u0)
        hi = min(hi, u1)
    return lo <= hi


@njit(cache=True, nogil=True)
def _clip(lo, hi, k, r):
    """Intersect [lo, hi] with {t : k·t ≤ r}."""
    if k > TINY:
        hi = min(hi, r / k)
    elif k < -TINY:
        lo = max(lo, r / k)
    elif r < 0.0:
        hi = lo - 1.0
    return lo, hi


@njit(cache=True, nogil=True)
def _axis_bounds(a, h, d, lo_edge, hi_edge):
    """Bounds on u from lo_edge ≤ a + t·h + u·d ≤ hi_edge, as lines u = p + q·t.

    Returns (has_u, lower_p, lower_q, upper_p, upper_q); when d is zero the
    constraint is on t alone and the returned lines encode it as 0 ≤ (p + q·t)
    for the lower and upper edge."""
    if abs(d) < TINY:
        # a + t·h ≥ lo_edge  and  a + t·h ≤ hi_edge
        return False, a - lo_edge, h, hi_edge - a, -h
    p0 = (lo_edge - a) / d
    q0 = -h / d
    p1 = (hi_edge - a) / d
    q1 = -h / d
    if d > 0.0:
        return True, p0, q0, p1, q1
    return True, p1, q1, p0, q0


@njit(cache=True, nogil=True)
def sweep_interval(ax, ay, dx, dy, length, hx, hy, x0, x1, y0, y1, tlo, thi):
    """The times t in [tlo, thi] at which the segment {a + t·h + u·d : 0 ≤ u ≤ length}
    meets the rectangle: a sonar ray carried along by the robot's motion h.

    The set is an interval (a convex set swept along a line); it is returned as
    (t_in, t_out), empty when t_in > t_out. Eliminating u (Fourier–Motzkin) leaves
    one linear inequality in t for each pair of a lower and an upper bound on u.
    """
    lo = tlo
    hi = thi
    hx_u, lxp, lxq, uxp, uxq = _axis_bounds(ax, hx, dx, x0, x1)
    hy_u, lyp, lyq, uyp, uyq = _axis_bounds(ay, hy, dy, y0, y1)
    if not hx_u:
        # 0 ≤ lxp + lxq·t  and  0 ≤ uxp + uxq·t
        lo, hi = _clip(lo, hi, -lxq, lxp)
        lo, hi = _clip(lo, hi, -uxq, uxp)
    if not hy_u:
        lo, hi = _clip(lo, hi, -lyq, lyp)
        lo, hi = _clip(lo, hi, -uyq, uyp)
    # u ≥ 0 and u ≤ length against the axis bounds
    if hx_u:
        lo, hi = _clip(lo, hi, lxq, length - lxp)  # lower_x ≤ length
        lo, hi = _clip(lo, hi, -uxq, uxp)  # 0 ≤ upper_x
    if hy_u:
        lo, hi = _clip(lo, hi, lyq, length - lyp)
        lo, hi = _clip(lo, hi, -uyq, uyp)
    if hx_u and hy_u:
        lo, hi = _clip(lo, hi, lxq - uyq, uyp - lxp)  # lower_x ≤ upper_y
        lo, hi = _clip(lo, hi, lyq - uxq, uxp - lyp)  # lower_y ≤ upper_x
    return lo, hi


@njit(cache=True, nogil=True)
def _slab_entry(px, py, hx, hy, x0, x1, y0, y1):
    """Entry time t ≥ 0 of the ray p + t·h into the rectangle, or INF."""
    lo = 0.0
    hi = INF
    if abs(hx) < TINY:
        if px < x0 or px > x1:
            return INF
    else:
        t0 = (x0 - px) / hx
        t1 = (x1 - px) / hx
        if t0 > t1:
            t0, t1 = t1, t0
        lo = max(lo, t0)
        hi = min(hi, t1)
    if abs(hy) < TINY:
        if py < y0 or py > y1:
            return INF
    else:
        t0 = (y0 - py) / hy
        t1 = (y1 - py) / hy
        if t0 > t1:
            t0, t1 = t1, t0
        lo = max(lo, t0)
        hi = min(hi, t1)
    if lo <= hi:
        return lo
    return INF


@njit(cache=True, nogil=True)
def _circle_entry(px, py, hx, hy, cx, cy, r):
    """Entry time t ≥ 0 of the ray p + t·h (h a unit vector) into a disk, or INF."""
    ox = px - cx
    oy = py - cy
    b = ox * hx + oy * hy
    c = ox * ox + oy * oy - r * r
    if c <= 0.0:
        return 0.0
    disc = b * b - c
    if b >= 0.0 or disc < 0.0:
        return INF
    return -b - math.sqrt(disc)


@njit(cache=True, nogil=True)
def disk_contact(px, py, hx, hy, r, x0, x1, y0, y1):
    """The distance the disk of radius r centred at p can travel along the unit vector h
    before it touches the rectangle: 0 if it already does, INF if it never will.
    (A ray against the rectangle grown by r, whose corners are quarter disks.)"""
    t = _slab_entry(px, py, hx, hy, x0 - r, x1 + r, y0, y1)
    t = min(t, _slab_entry(px, py, hx, hy, x0, x1, y0 - r, y1 + r))
    t = min(t, _circle_entry(px, py, hx, hy, x0, y0, r))
    t = min(t, _circle_entry(px, py, hx, hy, x0, y1, r))
    t = min(t, _circle_entry(px, py, hx, hy, x1, y0, r))
    t = min(t, _circle_entry(px, py, hx, hy, x1, y1, r))
    return t


@njit(cache=True, nogil=True)
def ray_distance(ax, ay, dx, dy, x0, x1, y0, y1):
    """Distance from (ax, ay) along the unit vector (dx, dy) to the rectangle, or INF."""
    return _slab_entry(ax, ay, dx, dy, x0, x1, y0, y1)
