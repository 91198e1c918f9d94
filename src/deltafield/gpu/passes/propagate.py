"""Propagation: N steps of face-based SH propagation (Kaplanyan & Dachsbacher
2010, 6 neighbours x 5 faces) of every field of an SHVolumes, accumulated, on
its storage buffers (``injected`` = ``accum`` = the injected field at the start;
PublishPass makes 3D textures of the result)."""

from __future__ import annotations

import numpy as np

from .. import programs, sh
from ..lpv import SHVolumes
from .base import RenderPass


# Work-group shape: long in x, the texture's fastest axis (measured fastest on
# llvmpipe among 4x4x4, 8x8x1, 16x2x2 and 32x1x1; see docs/performance.md).
LOCAL_SIZE = (8, 8, 1)


def transfer_coefficients() -> dict[str, float]:
    """The 5 numbers the 6 transfer matrices are made of (see propagate.comp.glsl)."""
    mats = sh.propagation_matrices()
    m = mats[0]  # +x; component 1 is x
    coeffs = {"a": m[0, 0], "b": m[0, 1], "c": m[1, 0], "d": m[1, 1], "e": m[2, 2]}
    for index, axis in enumerate(sh.AXES):
        k = int(np.argmax(np.abs(axis))) + 1
        sign = float(axis[k - 1])
        expected = np.eye(4) * coeffs["e"]
        expected[0, 0] = coeffs["a"]
        expected[0, k] = sign * coeffs["b"]
        expected[k, 0] = sign * coeffs["c"]
        expected[k, k] = coeffs["d"]
        if not np.allclose(mats[index], expected, atol=1e-12):
            raise AssertionError("transfer matrices lost their symmetry")
    return {key: float(value) for key, value in coeffs.items()}


class PropagatePass(RenderPass):
    """N steps, accumulated (A_{k+1} = V + P A_k), never clamped."""

    name = "propagate"
    reads = {"opacity": "buffer of O's per-cell opacity (None: nothing blocks)"}
    writes = {"volumes": "SHVolumes: accum becomes injected + all propagated steps"}
    options = {"steps": "propagation steps", "occluded_fields": "fields 0..k-1 are blocked by the opacity"}

    def __init__(self, ctx):
        super().__init__(ctx)
        self._programs: dict[int, object] = {}

    def _program(self, fields: int):
        if fields not in self._programs:
            prog = programs.program(self.ctx, "propagate", ("comp",), defines={
                "LOCAL_X": LOCAL_SIZE[0], "LOCAL_Y": LOCAL_SIZE[1], "LOCAL_Z": LOCAL_SIZE[2], "VOLUMES": fields})
            for name, value in transfer_coefficients().items():
                prog[f"u_{name}"].value = value
            self._programs[fields] = prog
        return self._programs[fields]

    def run(self, *, opacity, volumes: SHVolumes, steps: int, occluded_fields: int = 0) -> None:
        prog = self._program(volumes.count)
        n = volumes.resolution
        prog["u_lpv_resolution"].value = n
        prog["u_occluded_fields"].value = occluded_fields if opacity is not None else 0
        if opacity is not None:
            opacity.bind_to_storage_buffer(3)
        groups = tuple(-(-n // size) for size in LOCAL_SIZE)
        volumes.injected.bind_to_storage_buffer(2)
        for _ in range(steps):
            volumes.accum.bind_to_storage_buffer(0)
            volumes.next.bind_to_storage_buffer(1)
            prog.run(*groups)
            # The next step reads what this one wrote.
            self.ctx.memory_barrier()
            volumes.swap()
