"""Central finite differences and AD Jacobians of casadi Functions, shared by the gradient tests."""

import casadi as ca
import numpy as np

__all__ = ["central_jacobian", "ad_jacobian", "FD_RTOL"]

# Central differences with step h = 1e-6 * max(|x|, 1) have truncation error about h^2 |f'''| and
# rounding error about eps |f| / h = 2e-10 |f|: 1e-6 relative separates a wrong derivative from noise.
FD_RTOL = 1e-6


def _flat(value):
    return np.asarray(ca.DM(value)).ravel()


def central_jacobian(fun, args, h_rel=1e-6, scale=None):
    """Jacobian of ``fun(*args)`` (all outputs stacked) w.r.t. every scalar entry of every input.

    ``scale`` gives the typical magnitude of each flattened input (default max(|x|, 1)), so that
    parameters such as a modulus of 1e7 Pa and a stiffness of 3e-4 N m^2 both get a relative step.
    """
    arrays = [np.atleast_1d(np.asarray(a, dtype=float)).copy() for a in args]
    shapes = [np.asarray(a).shape for a in args]
    flat = np.concatenate([a.ravel() for a in arrays]) if arrays else np.zeros(0)
    sizes = [a.size for a in arrays]

    def call(vec):
        parts, k = [], 0
        for size, shape in zip(sizes, shapes):
            parts.append(vec[k:k + size].reshape(shape) if shape else float(vec[k]))
            k += size
        out = fun(*parts)
        out = out if isinstance(out, (tuple, list)) else [out]
        return np.concatenate([_flat(o) for o in out])

    scale = np.maximum(np.abs(flat), 1.0) if scale is None else np.asarray(scale, float)
    cols = []
    for i in range(flat.size):
        h = h_rel * scale[i]
        up, down = flat.copy(), flat.copy()
        up[i] += h
        down[i] -= h
        cols.append((call(up) - call(down)) / (2 * h))
    return np.column_stack(cols)


def ad_jacobian(fun, args, sym):
    """The casadi Jacobian of all outputs w.r.t. all inputs of ``fun``, evaluated at ``args``."""
    xs = [sym.sym(fun.name_in(i), fun.size_in(i)) for i in range(fun.n_in())]
    outs = fun(*xs)
    outs = outs if isinstance(outs, (tuple, list)) else [outs]
    jac = ca.Function("J", xs, [ca.jacobian(ca.vertcat(*[ca.vec(o) for o in outs]),
                                            ca.vertcat(*[ca.vec(x) for x in xs]))])
    return np.array(jac(*args))
