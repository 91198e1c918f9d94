"""Render settings, each declared once: type, default, valid range, unit, help.

Everything else is derived from :class:`Settings`' fields:

* the scene file's ``[settings]`` schema (:func:`settings_model`, pydantic,
  unknown keys rejected, ranges enforced);
* the command line's setting overrides (``deltafield.commands.common``);
* the table in docs/scene-format.md (:func:`markdown_table`; a test checks the
  document holds exactly that table, ``python -m deltafield.scene.settings``
  prints it).

Which method reads which setting is declared by the method's registration
(``deltafield.methods.registry``); a setting marked ``common`` is read by every
method. Defaults are the paper's (Franke 2013) where it gives one.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass
from functools import cache
from typing import Annotated, Literal

# Setting names are also CLI flags: --lpv-resolution for lpv_resolution.
_META = "deltafield.setting"


def setting(default, help: str, *, unit: str = "", ge=None, gt=None, le=None, valid: str = "",
            common: bool = False):
    """A field of :class:`Settings` with what the schema, the CLI and the docs need."""
    return dataclasses.field(default=default, metadata={_META: {
        "help": help, "unit": unit, "ge": ge, "gt": gt, "le": le, "valid": valid, "common": common}})


@dataclass(frozen=True)
class Settings:
    """Render settings. Defaults are the paper's (Franke 2013)."""

    method: str = setting(
        "dvct", "the relighting method (the registry in deltafield.methods; docs/design.md): by default delta cone "
        "tracing, the closest to the path tracer at interactive cost (docs/evaluation.md); `dlpv` is the paper's",
        common=True)
    lpv_resolution: int = setting(
        32, "cells per edge of the cubic volume (N^3 cells); every method fits the lights' maps to the volume's box, "
        "which is snapped to whole cells", unit="cells", ge=4, le=256, common=True)
    propagation_steps: int = setting(32, "propagation iterations", ge=0, le=1024)
    rsm_resolution: int = setting(
        512, "side of each light's square reflective shadow map", unit="texels", ge=16, le=4096, common=True)
    vpl_offset_cells: float = setting(
        0.5, "VPLs are injected this far along their surface normal, so that a surface does not light "
        "(or darken) itself through the cell it lies in", unit="cells", ge=0.0, le=4.0)
    lookup_offset_cells: float = setting(
        0.5, "receivers read the volume this far along their normal; direct light is injected at the same "
        "distance in front of its surface, where that surface's own lookup reads it", unit="cells",
        ge=0.0, le=4.0)
    volume_scale: float = setting(
        4.0, "edge of the default volume in units of O's largest extent (below); O outside the volume takes "
        "no part", gt=1.0, le=100.0, common=True)
    direct_injection: Literal["two_step", "mu_only"] = setting(
        "two_step", "`two_step`: direct light injected + at rho's texels and - at mu's (the paper); `mu_only`: "
        "only the - at mu's texels, i.e. the light O takes from the real surfaces, without re-emitting it "
        "around O")
    propagate_direct: bool = setting(
        False, "false: the direct delta (light arriving at surfaces) joins the DLPV without propagating, since "
        "it has arrived; true: it propagates with the bounce light (the other reading of the paper; deeper "
        "shadows, twice the propagation cost; docs/radiometry.md)")
    object_occlusion: bool = setting(
        True, "O blocks the delta crossing its cells (a geometry volume of O); false: the paper's unoccluded "
        "propagation")
    blocked_bounce: bool = setting(
        False, "the delta also holds the real scene's bounce light that O blocks between real surfaces: mu's "
        "VPLs propagated through O's occlusion minus their free propagation, in the same single propagation. "
        "Off by default: measured against the path tracer it helps on one scene of three at 32 steps, two of "
        "three at 8 (docs/evaluation.md)", valid="needs `object_occlusion = true`")
    dir_vpls: int = setting(256, "VPLs of the `dir` method, per set (delta and object)", ge=1, le=4096)
    dir_visibility: Literal["none", "object"] = setting(
        "none", "VPL visibility of the `dir` method: `none` lets every VPL light its whole hemisphere; `object` "
        "weights each VPL's light by its transmittance through O (a march through O's opacity volume on the "
        "volume's grid) and adds a third set of `dir_vpls` VPLs, the real bounce O blocks (methods/dir.py)")
    dvct_cones: Literal[6, 9, 16, 32, 64] = setting(
        32, "cones per receiver of the `dvct` method, tiling the hemisphere (equal solid angles 2 pi / count, "
        "docs/radiometry.md); the error falls with the count on every evaluated scene and the cost grows with "
        "it (docs/evaluation.md)")
    dvct_start_cells: float = setting(
        2.0, "where `dvct`'s cones start, in cells along the receiver's normal: a trilinear sample reads cells up to "
        "one cell from where it is taken and a surface lies anywhere in its cell, so nearer than two cells a cone "
        "reads its own surface's opacity and emission", unit="cells", ge=0.5, le=4.0)
    dvct_gather_scale: Literal["auto", 1, 2, 4, 8, 16] = setting(
        "auto", "`dvct` gathers one pixel per scale x scale and brings it to every pixel by a depth- and "
        "normal-aware upsampling; `auto`: about one gather per volume cell on screen (the cell's size in pixels at "
        "the far side of the volume, 1 to 16), the finest the volume's light varies at (docs/evaluation.md "
        "measures the error it costs)", unit="pixels")
    environment_lights: int = setting(
        16, "the methods that need point lights (all but `dvct`) get the environment light median-cut into this "
        "many directional lights, each with its own shadow maps; `dvct` lights the photo it renders of a real scene "
        "(`render_real_scene`) so", ge=1, le=4096)
    dvct_environment_sources: int = setting(
        4, "`dvct` takes up to this many compact bright sources (lamps, windows, the sun: patches of the environment "
        "brighter than 4x the cone-averaged radiance about them, or than 4x the radiance within 60° of them) out of "
        "an environment light as shadow-mapped "
        "directional lights, whose crisp shadows and bounce the cones would blur; the rest of the environment stays "
        "with the cones (scene/environment.py: compact_sources; docs/evaluation.md measures 0-8)", ge=0, le=16)
    dvct_real_bounces: Literal[1, 2] = setting(
        2, "bounces of the real scene's own light in `dvct`'s model of it (`dvct_real_radiance = \"model\"`): 1, "
        "the lights' first bounce (their RSMs); 2, that light gathered once more by the cones at surfels on the real "
        "surfaces and sent on (built once with the lights); the bounce O blocks between real surfaces is the "
        "real scene's whole light, so 2 holds more of it (docs/evaluation.md measures both)")
    dvct_real_radiance: Literal["model", "photo"] = setting(
        "model", "where `dvct` takes the real scene's outgoing light from: `model`, the lights' first bounce on the "
        "modelled albedos (their RSMs); `photo`, the photo's radiance on the surfaces the camera sees (every bounce "
        "and every light the photo caught) and the model elsewhere (methods/photo_radiance.py; docs/evaluation.md "
        "measures both)", valid="`photo` needs a photo (background.image)")
    dvct_object_opacity: Literal["coverage", "extinction"] = setting(
        "coverage", "how `dvct`'s cones read O's cells (filled inside): `coverage` lets a footprint through by the "
        "share O leaves open, which holds for a solid O (an opaque ball under a sky: 1.1-1.3x the blocked "
        "irradiance, tests/test_environment.py) but lets a one-cell-thin O leak; `extinction` averages O's "
        "extinction over the footprint, which keeps a thin sheet opaque but over-darkens a solid O 1.7-3.9x. "
        "docs/evaluation.md measures both on every scene")
    light_registration: Literal["off", "scale", "scale_and_white_balance"] = setting(
        "off", "scale (and white-balance) the lights so that the render of the real scene matches the photo in "
        "a least-squares sense (needs a background image; reported in `timings.json`)", common=True)
    exposure: float = setting(
        1.0, "the only global knob: multiplies every output radiance (the photo's pixels included)", gt=0.0,
        le=1e9, valid="(0, 1e9]", common=True)


def declarations() -> list[tuple[dataclasses.Field, dict, type]]:
    """(field, metadata, Python type) of every setting, in declaration order."""
    hints = typing.get_type_hints(Settings)
    return [(f, f.metadata[_META], hints[f.name]) for f in dataclasses.fields(Settings)]


def common_settings() -> frozenset[str]:
    return frozenset(f.name for f, meta, _ in declarations() if meta["common"])


def choices(kind) -> tuple | None:
    return typing.get_args(kind) if typing.get_origin(kind) is Literal else None


def check_consistency(values: dict) -> None:
    """Rules between settings (ValueError with the reason)."""
    if values.get("blocked_bounce") and not values.get("object_occlusion", True):
        raise ValueError("blocked_bounce = true needs object_occlusion = true (O's occlusion is what blocks)")


@cache
def settings_model():
    """The pydantic model of ``[settings]``: strict types, the declared ranges,
    unknown keys rejected, ``method`` one of the registered methods."""
    from pydantic import BeforeValidator, ConfigDict, Field, create_model, model_validator

    from ..methods.registry import method_names

    fields = {}
    for f, meta, kind in declarations():
        if f.name == "method":
            kind = Literal[method_names()]
        bounds = {k: meta[k] for k in ("ge", "gt", "le") if meta[k] is not None}
        # Strict numbers and flags: "2.0" or true is not a number, 1 not a flag (an int is a float).
        if kind is int or kind is bool:
            constraint = Field(strict=True, **bounds)
        elif kind is float:
            constraint = Field(strict=True, allow_inf_nan=False, **bounds)
        else:
            constraint = Field()
        if choices(kind):
            # A choice is matched by equality, where true == 1 and 2.0 == 2: only the choice's own type.
            fields[f.name] = (Annotated[kind, constraint, BeforeValidator(_own_type_of(choices(kind)))], f.default)
            continue
        fields[f.name] = (Annotated[kind, constraint], f.default)

    def consistent(self):
        check_consistency(self.__dict__)
        return self

    return create_model("SettingsSpec", __config__=ConfigDict(extra="forbid"),
                        __validators__={"_consistent": model_validator(mode="after")(consistent)}, **fields)


def _own_type_of(options: tuple):
    """A validator passing a value whose type is one of ``options``' types (bool is not int)."""
    kinds = {type(c) for c in options}

    def check(value):
        if type(value) not in kinds:
            shown = ", ".join(f'"{c}"' if isinstance(c, str) else f"{c}" for c in options)
            raise ValueError(f"must be one of {shown}, got {value!r}")
        return value

    return check


def _type_name(kind) -> str:
    if choices(kind):
        kinds = {type(c) for c in choices(kind)}
        if kinds == {int, str}:
            return "integer or string"
        return "integer" if isinstance(choices(kind)[0], int) else "string"
    return {int: "integer", float: "float", bool: "bool", str: "string"}[kind]


def _valid(name: str, meta: dict, kind) -> str:
    if name == "method":
        from ..methods.registry import method_names

        return ", ".join(f'`"{m}"`' for m in method_names())
    if meta["valid"]:
        return meta["valid"]
    if choices(kind):
        return ", ".join(f'`"{c}"`' if isinstance(c, str) else f"{c}" for c in choices(kind))
    lo = meta["ge"] if meta["ge"] is not None else meta["gt"]
    if lo is not None and meta["le"] is not None:
        return f"{lo:g}..{meta['le']:g}" if meta["ge"] is not None else f"({lo:g}, {meta['le']:g}]"
    return ""


def markdown_table() -> str:
    """The ``[settings]`` table of docs/scene-format.md."""
    from ..methods.registry import methods_using

    rows = ["| key | type | unit | default | valid | methods | meaning |",
            "| --- | --- | --- | --- | --- | --- | --- |"]
    for f, meta, kind in declarations():
        default = f'`"{f.default}"`' if isinstance(f.default, str) else (
            str(f.default).lower() if isinstance(f.default, bool) else f"{f.default:g}")
        users = "all" if meta["common"] else ", ".join(f"`{m}`" for m in methods_using(f.name))
        rows.append(f"| `{f.name}` | {_type_name(kind)} | {meta['unit']} | {default} | {_valid(f.name, meta, kind)} "
                    f"| {users} | {meta['help']} |")
    return "\n".join(rows) + "\n"


if __name__ == "__main__":  # pragma: no cover - regenerates the docs table
    print(markdown_table(), end="")
