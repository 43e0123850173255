"""Fixed-step explicit integrators, chosen by name.

``euler`` is MATLAB/Simulink "ode1", ``bs3`` the Bogacki-Shampine pair's
3rd-order solution ("ode3"), ``rk4`` the classical Runge-Kutta scheme. They act
on a tuple of state components (Python floats, or numpy arrays for a batch), so
the same code serves one vehicle and many. ``f(t, x) -> tuple`` is the
derivative; the force is held constant over the step by the caller (ZOH).
"""

from __future__ import annotations

__all__ = ["INTEGRATORS", "ARRAY_INTEGRATORS", "euler", "bs3", "rk4"]


def euler(f, t, x, h):
    k1 = f(t, x)
    return tuple(a + h * b for a, b in zip(x, k1))


def bs3(f, t, x, h):
    k1 = f(t, x)
    k2 = f(t + 0.5 * h, tuple(a + 0.5 * h * b for a, b in zip(x, k1)))
    k3 = f(t + 0.75 * h, tuple(a + 0.75 * h * b for a, b in zip(x, k2)))
    c1, c2, c3 = 2.0 / 9.0 * h, 1.0 / 3.0 * h, 4.0 / 9.0 * h
    return tuple(a + c1 * b1 + c2 * b2 + c3 * b3 for a, b1, b2, b3 in zip(x, k1, k2, k3))


def rk4(f, t, x, h):
    hh = 0.5 * h
    k1 = f(t, x)
    k2 = f(t + hh, tuple(a + hh * b for a, b in zip(x, k1)))
    k3 = f(t + hh, tuple(a + hh * b for a, b in zip(x, k2)))
    k4 = f(t + h, tuple(a + h * b for a, b in zip(x, k3)))
    h6 = h / 6.0
    return tuple(a + h6 * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4))


INTEGRATORS = {"euler": euler, "ode1": euler, "bs3": bs3, "ode3": bs3, "rk4": rk4}


# The same schemes on one stacked numpy array (the batch path: one operation per stage
# instead of one per state component); f(t, x) -> array of x's shape.
def euler_array(f, t, x, h):
    return x + h * f(t, x)


def bs3_array(f, t, x, h):
    k1 = f(t, x)
    k2 = f(t + 0.5 * h, x + (0.5 * h) * k1)
    k3 = f(t + 0.75 * h, x + (0.75 * h) * k2)
    return x + (2.0 / 9.0 * h) * k1 + (1.0 / 3.0 * h) * k2 + (4.0 / 9.0 * h) * k3


def rk4_array(f, t, x, h):
    hh = 0.5 * h
    k1 = f(t, x)
    k2 = f(t + hh, x + hh * k1)
    k3 = f(t + hh, x + hh * k2)
    k4 = f(t + h, x + h * k3)
    k2 += k3
    k2 *= 2.0
    k2 += k1
    k2 += k4
    k2 *= h / 6.0
    return x + k2


ARRAY_INTEGRATORS = {"euler": euler_array, "ode1": euler_array, "bs3": bs3_array, "ode3": bs3_array, "rk4": rk4_array}
