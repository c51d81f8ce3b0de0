"""The one decorator of the solver kernels."""

from __future__ import annotations

from functools import partial

from numba import njit

#: ``@kernel``, ``@kernel(parallel=True)``, ``@kernel(inline="always")``:
#: numba's ``njit``, cached on disk, with fused multiply-adds as the only
#: fastmath freedom (no reassociation; NaN and infinity keep their IEEE
#: meaning).
kernel = partial(njit, cache=True, fastmath={"contract"})
