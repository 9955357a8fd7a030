"""The one way the worker compiles its hot loops: ``@jit`` (numba's ``njit``) with

* ``cache=True`` — compiled once per machine into ``__pycache__``, loaded in milliseconds by
  every later worker process;
* IEEE arithmetic — no ``fastmath``, so numba never fuses or reorders float operations:
  results depend on the inputs and the formula's written order only;
* numpy's error model — ``x / 0.0`` is ±inf or nan, as in the numpy code it replaced, not a
  ZeroDivisionError (the ray formulas rely on it for parallel lines).
"""

from __future__ import annotations

import numba

jit = numba.njit(cache=True, error_model="numpy")
