"""Shader loading: package data via importlib.resources, #include, defines.

Shaders live beside their pass (``passes/rsm.vert.glsl`` ...) and shared code in
``common/``. ``#include "common/sh.glsl"`` pulls a file in; compile errors are
reported with the file name and line of the offending source.
"""

from __future__ import annotations

import re
from importlib import resources

GLSL_VERSION = "#version 430 core"
_INCLUDE = re.compile(r'^\s*#include\s+"([^"]+)"\s*$')


def _read(relpath: str) -> str:
    return resources.files("deltafield.gpu").joinpath(relpath).read_text(encoding="utf-8")


def expand(relpath: str, defines: dict[str, object] | None = None) -> tuple[str, list[tuple[str, int]]]:
    """Source text with includes expanded, plus a map from output line to (file, line)."""
    lines: list[str] = [GLSL_VERSION]
    origin: list[tuple[str, int]] = [("<version>", 0)]
    for key, value in (defines or {}).items():
        lines.append(f"#define {key} {value}")
        origin.append(("<defines>", 0))

    def add(path: str, seen: tuple[str, ...]) -> None:
        if path in seen:
            raise RuntimeError(f"recursive #include of {path}")
        for number, line in enumerate(_read(path).splitlines(), start=1):
            match = _INCLUDE.match(line)
            if match:
                add(match.group(1), seen + (path,))
            else:
                lines.append(line)
                origin.append((path, number))

    add(relpath, ())
    return "\n".join(lines) + "\n", origin


def _explain(error: Exception, origins: dict[str, list[tuple[str, int]]]) -> str:
    text = str(error)
    out = [text]
    for match in re.finditer(r"(\d+):(\d+)\(\d+\)|0:(\d+)", text):
        groups = match.groups()
        line = int(groups[1] or groups[2])
        for stage, origin in origins.items():
            if 0 < line <= len(origin):
                path, number = origin[line - 1]
                out.append(f"  {stage}: output line {line} is {path}:{number}")
    return "\n".join(out)


def program(ctx, stem: str, stages: tuple[str, ...], defines: dict[str, object] | None = None,
            vertex: str | None = None):
    """Compile ``passes/<stem>.<stage>.glsl`` for each stage ('vert', 'frag',
    'comp'); ``vertex`` names a vertex stage shared by several passes
    (``passes/<vertex>.vert.glsl``: "fullscreen", "mesh")."""
    sources: dict[str, str] = {}
    origins: dict[str, list[tuple[str, int]]] = {}
    for stage in stages:
        path_stem = vertex if stage == "vert" and vertex else stem
        sources[stage], origins[stage] = expand(f"passes/{path_stem}.{stage}.glsl", defines)
    try:
        if stages == ("comp",):
            return ctx.compute_shader(sources["comp"])
        return ctx.program(vertex_shader=sources["vert"], fragment_shader=sources.get("frag"))
    except Exception as exc:
        raise RuntimeError(f"shader {stem} failed to compile:\n{_explain(exc, origins)}") from None
