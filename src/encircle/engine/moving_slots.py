"""The rotating formation's slots inside the compiled law (:mod:`encircle.model.orbit`).

With ``omega = par[ORBIT]`` the slots are ``P_i(t) = Rot(omega t) P_i(0)``, ``P_i' = omega J
P_i``, ``P_i'' = -omega^2 P_i``. The law (``eqn:controllerCJ``) runs in the error
coordinates ``q_i = p_i - P_i(t)``: its pair terms take ``ph_i = p_i - P_i(t)`` and
``p'_i - P'_i(t)`` (:func:`slot_at`, :func:`slot_velocity_x`, :func:`slot_velocity_y`), and
its solve for ``x_i = p''_i - P''_i`` is solved for ``p''_i`` itself with the right-hand side
``c_i + sum_j a_ij (P''_i - P''_j) + a_it P''_i`` (:func:`dense_slot_terms`,
:func:`list_slot_terms`), the same matrix. ``omega = 0`` never reaches these kernels: the
fixed slots' arithmetic is the paper's, bit for bit.
"""

import numpy as np
from numba import njit

__all__ = ["slot_turn", "slot_at", "slot_velocity_x", "slot_velocity_y", "relative_state",
           "dense_slot_terms", "list_slot_terms"]


@njit(cache=True, inline="always")
def slot_turn(t, omega):
    """``(cos, sin)`` of the formation's angle ``omega t`` at time ``t``."""
    th = omega * t
    return np.cos(th), np.sin(th)


@njit(cache=True, inline="always")
def slot_at(offsets, i, cs, sn):
    """``P_i(t) = Rot(theta) P_i(0)`` of row ``i`` of ``offsets (n, 2)``, ``cs, sn`` the
    cosine and sine of ``theta = omega t``."""
    return (cs * offsets[i, 0] - sn * offsets[i, 1], sn * offsets[i, 0] + cs * offsets[i, 1])


@njit(cache=True, inline="always")
def slot_velocity_x(omega, px, py):
    """x of ``P_i' = omega J P_i = omega (-P_y, P_x)`` at the slot ``(px, py)``."""
    return -omega * py


@njit(cache=True, inline="always")
def slot_velocity_y(omega, px, py):
    """y of ``P_i' = omega J P_i`` at the slot ``(px, py)``."""
    return omega * px


@njit(cache=True, inline="always")
def relative_state(px, py, vx, vy, offsets, i, cs, sn, omega):
    """UAV ``i``'s position and velocity relative to its slot, ``(p_i - P_i(t), p'_i -
    P'_i(t))`` as four numbers, from its position ``(px, py)`` and velocity ``(vx, vy)``;
    with ``omega = 0`` the fixed offset and its own velocity (the paper's arithmetic, bit for
    bit)."""
    if omega == 0.0:
        return px - offsets[i, 0], py - offsets[i, 1], vx, vy
    ox, oy = slot_at(offsets, i, cs, sn)
    return (px - ox, py - oy, vx - slot_velocity_x(omega, ox, oy),
            vy - slot_velocity_y(omega, ox, oy))


@njit(cache=True, inline="always")
def dense_slot_terms(n, W, offsets, cs, sn, omega, c):
    """Add the slots' accelerations to the consensus right-hand side ``c[:, :2]``:
    ``c_i += sum_j a_ij (P''_i - P''_j) + a_it P''_i`` with ``P'' = -omega^2 P(t)``, the
    weights ``W (n+1, n+1)`` (the target's in column ``n``; module docstring)."""
    k = -omega * omega
    for i in range(n):
        pix, piy = slot_at(offsets, i, cs, sn)
        sx = W[i, n] * pix
        sy = W[i, n] * piy
        for j in range(n):
            w = W[i, j]
            if j != i and w > 0.0:
                pjx, pjy = slot_at(offsets, j, cs, sn)
                sx += w * (pix - pjx)
                sy += w * (piy - pjy)
        c[i, 0] += k * sx
        c[i, 1] += k * sy


@njit(cache=True, inline="always")
def list_slot_terms(n, nbr, cnt, wgt, tw, offsets, cs, sn, omega, c):
    """:func:`dense_slot_terms` over neighbour lists (``nbr, cnt`` with weights ``wgt (n,
    cap)``, the target's ``tw (n,)``)."""
    k = -omega * omega
    for i in range(n):
        pix, piy = slot_at(offsets, i, cs, sn)
        sx = tw[i] * pix
        sy = tw[i] * piy
        for q in range(min(cnt[i], nbr.shape[1])):
            w = wgt[i, q]
            if w > 0.0:
                pjx, pjy = slot_at(offsets, nbr[i, q], cs, sn)
                sx += w * (pix - pjx)
                sy += w * (piy - pjy)
        c[i, 0] += k * sx
        c[i, 1] += k * sy
