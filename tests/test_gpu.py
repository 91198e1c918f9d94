"""The gpu package: the context's failures, the volume's placement, the camera's
projection, and the kernels against the NumPy oracle on small grids with random inputs."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import pytest

from deltafield.gpu import camera as cam
from deltafield.gpu.lpv import Atlas, LPVGrid, SHVolumes, grid_for
from deltafield.gpu.passes.base import RenderPass
from deltafield.gpu.passes.combine import CombinePass
from deltafield.gpu.passes.compact import CompactPass
from deltafield.gpu.passes.inject import InjectionOffsets, InjectPass
from deltafield.gpu.passes.propagate import PropagatePass
from deltafield.gpu.passes.publish import PublishPass
from deltafield.gpu.passes.resolve import ResolvePass
from deltafield.methods.dlpv import propagate_delta
from deltafield.oracle import lpv, sh
from deltafield.scene.demo import demo_scene
from deltafield.scene.model import Camera
from helpers import small_demo

# -- the context ------------------------------------------------------------------------
# Failures are tested in a child process: drivers read their environment once per process.


def test_no_gl_context_is_one_clear_line(cli, tmp_path):
    out = tmp_path / "out"
    run = cli.in_fresh_process("demo", "--out", out, DELTAFIELD_GL_BACKEND="no-such-backend")
    code, err = run.rc, run.err_lines
    assert code == 2
    assert len(err) == 1 and err[0].startswith("deltafield: error:")
    assert "OpenGL" in err[0] and "Traceback" not in err[0]
    assert not out.exists()


def test_too_old_gl_names_the_version(cli, tmp_path):
    out = tmp_path / "out"
    run = cli.in_fresh_process("demo", "--out", out, MESA_GL_VERSION_OVERRIDE="3.3")
    code, err = run.rc, run.err_lines
    assert code == 2
    assert len(err) == 1 and "OpenGL 4.3" in err[0] and "offers 3.3" in err[0]
    assert not out.exists()


# -- the volume's placement and the camera --------------------------------------------------


def test_volume_moves_by_whole_cells_with_the_object():
    scene = demo_scene(64, 48)
    grid = grid_for(scene)
    for shift in ([0.0123, 0.0, -0.0371], [0.3, 0.0, 0.11]):
        moved = demo_scene(64, 48)
        m = moved.synthetic[0].object_to_world.copy()
        m[:3, 3] += shift
        moved.synthetic = [moved.synthetic[0].with_transform(m)]
        g = grid_for(moved)
        assert g.cell_size_m == grid.cell_size_m
        # the origin stays on the same world lattice of cells
        cells = (g.origin_world - grid.origin_world) / grid.cell_size_m
        assert np.allclose(cells, np.round(cells), atol=1e-9)
        # and the volume still holds the object
        lo, hi = moved.synthetic[0].bounds_world()
        assert np.all(lo >= g.origin_world) and np.all(hi <= g.max_world)


def test_projection_matrix_matches_cv2():
    scene = small_demo()
    k = np.array([[305.0, 0, 150.2], [0, 300.0, 118.9], [0, 0, 1]])
    camera = Camera(320, 240, k, np.zeros(5), scene.camera.world_to_camera)
    pts = np.random.default_rng(1).uniform(-0.3, 0.3, size=(50, 3))
    rvec, _ = cv2.Rodrigues(camera.world_to_camera[:3, :3])
    want, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), rvec, camera.world_to_camera[:3, 3], k, None)
    assert np.allclose(cam.project_points(camera, pts), want.reshape(-1, 2), atol=1e-6)


# -- passes: declarations, and the kernels against the oracle ----------------------------------------------------------

def test_a_pass_must_take_exactly_what_it_declares():
    with pytest.raises(TypeError, match="declares"):
        class Wrong(RenderPass):  # noqa: F841 - defining it is the test
            name = "wrong"
            reads = {"gbuffer": "in"}
            writes = {"target": "out"}

            def run(self, *, gbuffer) -> None:
                pass


RES = 8
CELL = 0.1
ORIGIN = np.array([-0.4, 0.0, -0.4])


@dataclass
class FakeRSM:
    pos_id: object
    normal: object
    flux: object
    flux_in: object
    resolution: int


def _random_rsm(ctx, rng, n_side, ids):
    n = n_side * n_side
    # Points well inside their cells so float32 and float64 agree on the cell.
    cells = rng.integers(0, RES, size=(n, 3))
    pos = ORIGIN + (cells + 0.5 + rng.uniform(-0.35, 0.35, size=(n, 3))) * CELL
    normal = rng.normal(size=(n, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    data = {"pos": pos, "id": ids, "normal": normal, "flux": rng.uniform(0, 1, (n, 3)),
            "flux_in": rng.uniform(0, 2, (n, 3))}

    def tex(arr3, w=0.0):
        rgba = np.concatenate([arr3, np.broadcast_to(np.asarray(w, dtype=np.float64).reshape(-1, 1), (n, 1))], axis=1)
        return ctx.texture((n_side, n_side), 4, rgba.astype("f4").tobytes(), dtype="f4")

    return FakeRSM(tex(pos, ids), tex(normal), tex(data["flux"]), tex(data["flux_in"]), n_side), data


def _volume_from_atlas(ctx, atlas, textures):
    vol = SHVolumes(ctx, RES, 1, "test")
    ResolvePass(ctx).run(atlas=atlas, triple=textures, volumes=vol)
    return vol


def _inject_delta(ctx, atlas, grid, rho, mu, settings, first_object_id=None):
    """The delta injection of one RSM pair, as the DLPV (or, with ``first_object_id``,
    dvct) runs it: compaction, then injection."""
    texel_list = CompactPass(ctx).make_list(rho.resolution, "test")
    CompactPass(ctx).run(rsm_rho=rho, rsm_mu=mu, texel_list=texel_list,
                         points_per_texel=InjectPass.points_per_texel(first_object_id))
    InjectPass(ctx).run(rsm_rho=rho, rsm_mu=mu, texel_list=texel_list, grid=grid, offsets=settings, atlas=atlas,
                        first_object_id=first_object_id)


def _propagate(ctx, vol, steps, **options):
    """Propagation and publication, as the LPV of mu is built (test helper)."""
    PropagatePass(ctx).run(volumes=vol, steps=steps, opacity=options.get("opacity"),
                           occluded_fields=options.get("occluded_fields", 0))
    PublishPass(ctx).run(unpropagated=None, volumes=vol)


def _rel(a, b):
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-30))


@pytest.mark.parametrize("mode", ["two_step", "mu_only"])
def test_delta_injection_matches_oracle(ctx, mode):
    rng = np.random.default_rng(7)
    n_side = 16
    ids_rho = rng.integers(0, 3, n_side * n_side).astype(float)
    ids_mu = np.where(rng.uniform(size=ids_rho.shape) < 0.5, ids_rho, rng.integers(0, 2, ids_rho.shape))
    rho_tex, rho = _random_rsm(ctx, rng, n_side, ids_rho)
    mu_tex, mu = _random_rsm(ctx, rng, n_side, ids_mu.astype(float))
    settings = InjectionOffsets(vpl_offset_cells=0.0, lookup_offset_cells=0.0, direct_rho_term=mode == "two_step")
    grid = LPVGrid(ORIGIN, CELL, RES)
    atlas = Atlas.make(ctx, RES, "test")
    atlas.clear()
    _inject_delta(ctx, atlas, grid, rho_tex, mu_tex, settings)
    got_all = _volume_from_atlas(ctx, atlas, atlas.everything).read_injected()
    got_ind = _volume_from_atlas(ctx, atlas, atlas.indirect).read_injected()
    want_all, want_ind = lpv.inject_rsm_pair(RES, ORIGIN, CELL, rho, mu, settings)
    assert np.abs(want_all).max() > 0 and np.abs(want_ind).max() > 0
    assert _rel(got_all, want_all) < 1e-4
    assert _rel(got_ind, want_ind) < 1e-4


def test_split_injection_puts_os_own_vpls_apart_from_the_rest(ctx):
    """dvct's injection (two points a texel, VPLs only): rho's texels on O in the
    first triple alone, every other VPL (+ and -) in the second alone; together
    the DLPV's VPLs (its indirect triple), and O's part those of O's texels."""
    rng = np.random.default_rng(11)
    n_side = 16
    ids_rho = rng.integers(0, 3, n_side * n_side).astype(float)  # id 2: O
    ids_mu = np.where(rng.uniform(size=ids_rho.shape) < 0.5, ids_rho, rng.integers(0, 2, ids_rho.shape))
    ids_mu = np.where(ids_mu == 2, 1, ids_mu).astype(float)  # O is not in mu
    rho_tex, rho = _random_rsm(ctx, rng, n_side, ids_rho)
    mu_tex, mu = _random_rsm(ctx, rng, n_side, ids_mu)
    settings = InjectionOffsets(vpl_offset_cells=0.0, lookup_offset_cells=0.0, direct_rho_term=True)
    grid = LPVGrid(ORIGIN, CELL, RES)
    split, whole = Atlas.make(ctx, RES, "test.split"), Atlas.make(ctx, RES, "test.whole")
    split.clear()
    whole.clear()
    _inject_delta(ctx, split, grid, rho_tex, mu_tex, settings, first_object_id=2.0)
    _inject_delta(ctx, whole, grid, rho_tex, mu_tex, settings)
    own = _volume_from_atlas(ctx, split, split.everything).read_injected()
    rest = _volume_from_atlas(ctx, split, split.indirect).read_injected()
    vpls = _volume_from_atlas(ctx, whole, whole.indirect).read_injected()
    assert np.abs(own).max() > 0 and np.abs(rest).max() > 0
    assert _rel(own + rest, vpls) < 1e-4
    on_o = dict(rho, id=np.where(rho["id"] == 2.0, 2.0, 0.0))  # O's texels alone, against nothing
    want_own = lpv.inject_rsm_pair(RES, ORIGIN, CELL, on_o, dict(on_o, id=np.zeros_like(on_o["id"])), settings)[1]
    assert _rel(own, want_own) < 1e-4


def test_injection_offsets_move_points_by_cells(ctx):
    """VPLs and direct light sit the set number of cells along the texel's normal."""
    settings = InjectionOffsets(vpl_offset_cells=1.0, lookup_offset_cells=1.0, direct_rho_term=True)
    pos = ORIGIN + (np.array([[3, 3, 3]]) + 0.5) * CELL
    normal = np.array([[0.0, 1.0, 0.0]])
    rho = {"pos": pos, "id": np.array([2.0]), "normal": normal, "flux": np.ones((1, 3)), "flux_in": np.ones((1, 3))}
    mu = dict(rho, id=np.array([1.0]), pos=pos + [[0.0, -2 * CELL, 0.0]])

    def fake(d):
        def tex(a, w=0.0):
            rgba = np.c_[a, np.full(1, w) if np.isscalar(w) else w]
            return ctx.texture((1, 1), 4, rgba.astype("f4").tobytes(), dtype="f4")
        return FakeRSM(tex(d["pos"], d["id"]), tex(d["normal"]), tex(d["flux"]), tex(d["flux_in"]), 1)

    atlas = Atlas.make(ctx, RES, "test")
    atlas.clear()
    _inject_delta(ctx, atlas, LPVGrid(ORIGIN, CELL, RES), fake(rho), fake(mu), settings)
    got = _volume_from_atlas(ctx, atlas, atlas.everything).read_injected()
    want, _ = lpv.inject_rsm_pair(RES, ORIGIN, CELL, rho, mu, settings)
    occupied = {tuple(c) for c in np.argwhere(np.abs(want[..., 0, 0]) > 0)}
    # rho's VPL and direct light both land one cell above rho's texel: (z, y, x) = (3, 4, 3);
    # mu's texel sits two cells lower, so its terms land at y = 2.
    assert occupied == {(3, 4, 3), (3, 2, 3)}
    assert _rel(got, want) < 1e-4


@pytest.mark.parametrize("steps,count", [(1, 1), (4, 2)])
def test_propagation_matches_oracle(ctx, steps, count):
    rng = np.random.default_rng(steps)
    fields = [rng.normal(size=(RES, RES, RES, 3, 4)) for _ in range(count)]
    vol = SHVolumes(ctx, RES, count, "test")
    vol.upload(fields)
    _propagate(ctx, vol, steps)
    for index, v0 in enumerate(fields):
        want = lpv.propagate(v0, steps)
        assert _rel(vol.read_accum(index), want) < 1e-4
        # the injected field is kept as it was
        assert np.array_equal(vol.read_injected(index), v0.astype(np.float32))
        # and the published 3D textures hold the accumulation, read back (z, y, x, channel)
        published = np.stack([np.frombuffer(t.read(), dtype=np.float32).reshape(RES, RES, RES, 4)
                              for t in vol.textures[index]], axis=3)
        assert np.array_equal(published, vol.read_accum(index))


def test_glsl_sh_matches_oracle(ctx):
    """sh.glsl's basis, clamped cosine and receive() against oracle/sh.py."""
    from deltafield.gpu import programs

    src, _ = programs.expand("common/sh.glsl")
    body = src.split("\n", 1)[1]
    prog = ctx.compute_shader("#version 430 core\n" + body + """
layout(local_size_x = 1) in;
layout(std430, binding = 0) buffer Dirs { vec4 dirs[]; };
layout(std430, binding = 1) buffer Out { vec4 outv[]; };
void main() {
    uint i = gl_GlobalInvocationID.x;
    vec3 w = dirs[i].xyz;
    outv[3u * i] = sh_basis(w);
    outv[3u * i + 1u] = sh_clamped_cos(w);
    outv[3u * i + 2u] = vec4(sh_receive(sh_diffuse_emitter(2.0, w), -w), 0.0, 0.0, 0.0);
}
""")
    rng = np.random.default_rng(0)
    w = rng.normal(size=(32, 3))
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    dirs = ctx.buffer(np.c_[w, np.zeros(32)].astype("f4").tobytes())
    out = ctx.buffer(reserve=32 * 3 * 16)
    dirs.bind_to_storage_buffer(0)
    out.bind_to_storage_buffer(1)
    prog.run(32)
    ctx.memory_barrier()
    got = np.frombuffer(out.read(), dtype="f4").reshape(32, 3, 4)
    assert np.allclose(got[:, 0], sh.basis(w), atol=1e-6)
    assert np.allclose(got[:, 1], sh.clamped_cos(w), atol=1e-6)
    want_receive = np.sum(sh.vpl_coeffs(np.full((32, 1), 2.0), w)[:, 0] * sh.clamped_cos(w), axis=-1)
    assert np.allclose(got[:, 2, 0], want_receive, atol=1e-5)


def test_occluded_propagation_matches_oracle(ctx):
    """Field 0 blocked by O's opacity, field 1 free."""
    rng = np.random.default_rng(11)
    fields = [rng.normal(size=(RES, RES, RES, 3, 4)) for _ in range(2)]
    opacity = rng.uniform(0.0, 1.0, size=(RES, RES, RES)) * (rng.uniform(size=(RES, RES, RES)) < 0.3)
    vol = SHVolumes(ctx, RES, 2, "test")
    vol.upload(fields)
    buf = ctx.buffer(opacity.astype("f4").tobytes())
    _propagate(ctx, vol, 3, opacity=buf, occluded_fields=1)
    want0 = lpv.propagate(fields[0], 3, opacity)
    assert _rel(vol.read_accum(0), want0) < 1e-4
    assert _rel(vol.read_accum(1), lpv.propagate(fields[1], 3)) < 1e-4
    assert np.array_equal(vol.read_published(0), vol.read_accum(0))
    assert np.array_equal(vol.read_published(1), vol.read_accum(1))


def test_blocked_bounce_propagation_matches_oracle(ctx):
    """Field 0 = P_O(V_0 + V_B) - P(V_B): the delta plus the change O's occlusion
    makes to B's light; field 1 untouched; B itself unchanged."""
    rng = np.random.default_rng(13)
    fields = [rng.normal(size=(RES, RES, RES, 3, 4)) for _ in range(2)]
    bounce = rng.normal(size=(RES, RES, RES, 3, 4))
    opacity = rng.uniform(0.0, 1.0, size=(RES, RES, RES)) * (rng.uniform(size=(RES, RES, RES)) < 0.3)
    buf = ctx.buffer(opacity.astype("f4").tobytes())
    combine, prop = CombinePass(ctx), PropagatePass(ctx)
    mu = SHVolumes(ctx, RES, 1, "test_mu")
    mu.upload([bounce])
    _propagate(ctx, mu, 3)
    vol = SHVolumes(ctx, RES, 2, "test")
    vol.upload(fields)
    propagate_delta(combine, prop, vol, 3, buf, blocked=mu)
    want0 = lpv.propagate(fields[0] + bounce, 3, opacity) - lpv.propagate(bounce, 3)
    assert _rel(vol.read_accum(0), want0) < 1e-4
    assert _rel(vol.read_accum(1), lpv.propagate(fields[1], 3)) < 1e-4
    assert _rel(mu.read_accum(0), lpv.propagate(bounce, 3)) < 1e-4
    # Without O the blocked light is nothing: the field is the plain propagation.
    vol.upload(fields)
    propagate_delta(combine, prop, vol, 3, ctx.buffer(np.zeros_like(opacity, dtype="f4").tobytes()), blocked=mu)
    assert _rel(vol.read_accum(0), lpv.propagate(fields[0], 3)) < 1e-4
    with pytest.raises(ValueError, match="one-field"):
        propagate_delta(combine, prop, vol, 1, None, blocked=vol)


def test_opacity_of_a_box_is_its_surface_seen_from_random_directions():
    """Each face of area A covers A/2 of a cell's cross-section on average (mean |cos| = 1/2)."""
    from deltafield.gpu.occlusion import object_opacity
    from deltafield.scene.model import MeshInstance
    from deltafield.scene.shapes import box_mesh

    grid = LPVGrid(np.zeros(3), 0.1, 8)
    verts, faces = box_mesh(0.02, 0.02, 0.02)  # far smaller than a cell: one cell holds it
    m = np.eye(4)
    m[:3, 3] = [0.35, 0.45, 0.55]
    alpha = object_opacity(grid, [MeshInstance("b", verts, faces, m, np.ones(3))])
    assert np.count_nonzero(alpha) == 1
    assert np.isclose(alpha[5, 4, 3], 6 * 0.02**2 / 2 / 0.1**2, rtol=1e-6)
    # a large box: a face crossing a cell blocks half of it; cells away from the faces are clear
    verts, faces = box_mesh(0.5, 0.5, 0.5)
    m[:3, 3] = [0.4, 0.4, 0.4]  # faces at 0.15 and 0.65: through the middle of cells 1 and 6
    alpha = object_opacity(grid, [MeshInstance("B", verts, faces, m, np.ones(3))])
    assert np.isclose(alpha[1, 3, 3], 0.5, rtol=0.03)
    assert alpha[4, 4, 4] == 0.0 and alpha.max() <= 1.0
