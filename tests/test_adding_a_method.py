"""docs/design.md's "Adding a method", proved: a method defined here, through
the public interface alone (a settings dataclass, a Renderer subclass, a
MethodSpec registered), appears in ``--method``, the scene schema and its
tables, the command line's overrides, the limits and the viewer's settings,
and renders; no file of the package is touched."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from deltafield import limits
from deltafield.methods import MethodSpec, get_method, method_names, open_renderer, register, unregister
from deltafield.methods.dr.renderer import DRRenderer
from deltafield.scene.loader import load_scene
from deltafield.scene.settings import MethodSettings, markdown_table, setting
from deltafield.scene.settings_schema import settings_model
from helpers import EXAMPLES, tiny_demo


@dataclass(frozen=True)
class EchoSettings(MethodSettings):
    shadow_gain: float = setting(1.0, "scales the shadow-mapped delta", ge=0.0, le=2.0, flat="echo_shadow_gain")


class EchoRenderer(DRRenderer):
    """``dr`` under another name, its shadow-mapped delta scaled by its one
    setting: at a gain of 1 its images are dr's, bit for bit."""

    def end_camera_side(self, stage):
        super().end_camera_side(stage)
        self._scale_delta()

    def relight_real_scene(self, gbuffer_mu):
        super().relight_real_scene(gbuffer_mu)
        self._scale_delta()

    def _scale_delta(self):
        """rho's direct irradiance moved towards mu's: E_mu + gain (E_rho - E_mu)."""
        gain = self.scene.settings.method_settings.shadow_gain
        if gain != 1.0:
            rho = np.frombuffer(self.direct_tex.read(), np.float32)
            mu = np.frombuffer(self.direct_mu_tex.read(), np.float32)
            self.direct_tex.write(np.ascontiguousarray(mu + np.float32(gain) * (rho - mu)).tobytes())


@pytest.fixture
def echo():
    spec = register(MethodSpec("echo", EchoRenderer, settings=EchoSettings, page_settings=("echo_shadow_gain",),
                               preview=lambda settings, common: {}, help="dr, echoed (a test's method)"))
    yield spec
    unregister("echo")
    assert "echo" not in method_names()


def test_a_method_registered_outside_the_package_is_everywhere(echo, cli, tmp_path):
    assert "echo" in method_names() and get_method("echo") is echo
    # the command line: --method and its own flag
    usage = cli("render", "--help").out
    assert "echo" in usage and "--echo-shadow-gain" in usage
    # the schema: a flat key and a [settings.echo] table, and the docs' tables
    model = settings_model()
    assert "echo_shadow_gain" in model.model_fields and "echo" in model.model_fields
    assert "`[settings.echo]`" in markdown_table()
    text = (EXAMPLES / "tabletop" / "scene.toml").read_text(encoding="utf-8")
    path = tmp_path / "scene.toml"
    path.write_text(text.replace("[settings]\n", '[settings]\nmethod = "echo"\n') + "\n[settings.echo]\n"
                    "shadow_gain = 0.5\n", encoding="utf-8")
    assert load_scene(path).settings.method_settings == EchoSettings(0.5)
    path.write_text(text.replace("[settings]\n", '[settings]\nmethod = "echo"\ndvct_cones = 16\n'), encoding="utf-8")
    with pytest.raises(Exception, match="settings.dvct_cones: the echo method does not read it"):
        load_scene(path)
    # the limits: its estimate is dr's (it allocates what dr does)
    scene, dr = tiny_demo(method="echo"), tiny_demo(method="dr")
    assert limits.estimate(scene).gpu_bytes == limits.estimate(dr).gpu_bytes > 0
    # the viewer's page: its setting is offered, shown while it is the method
    from deltafield.viewer.controls import per_method_settings
    from deltafield.viewer.core import preview_settings

    assert per_method_settings(scene.settings)["echo_shadow_gain"] == (None, True)
    assert per_method_settings(dr.settings)["echo_shadow_gain"] == (None, False)
    assert preview_settings(scene.settings).method == "echo"


def test_the_registered_method_renders_through_open_renderer(echo, ctx):
    with open_renderer(tiny_demo(method="dr"), ctx) as renderer:
        renderer.render_frame()
        want = renderer.images().composite
    with open_renderer(tiny_demo(method="echo"), ctx) as renderer:
        assert isinstance(renderer, EchoRenderer) and renderer.method == "echo"
        renderer.render_frame()
        same = renderer.images().composite
    assert np.array_equal(same, want)  # at a gain of 1, dr's image
    with open_renderer(tiny_demo(method="echo", echo_shadow_gain=0.0), ctx) as renderer:
        renderer.render_frame()
        no_shadow = renderer.images()
    # at 0 the delta is gone: the real surfaces show the photo (a flat 0.5), in the composite and the delta panel
    real = no_shadow.coverage == 0.0
    assert np.abs(want - no_shadow.composite)[real].max() > 0.01  # the shadow was there, and is not now
    assert np.abs(no_shadow.composite - no_shadow.background)[real].max() < 1e-6
    assert np.abs(no_shadow.delta_only - no_shadow.background).max() < 1e-6
