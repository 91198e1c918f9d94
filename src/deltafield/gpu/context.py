"""The one place an OpenGL context is made.

Headless through EGL by default, so the same code path runs on a server GPU and
on Mesa's llvmpipe in CI. Compute shaders need OpenGL 4.3.
"""

from __future__ import annotations

import os

from ..errors import GPUError

REQUIRED_GL = 430


def create_context(backend: str | None = None):
    """Create a standalone moderngl context or raise GPUError with one clear line."""
    try:
        import moderngl
    except ImportError as exc:  # pragma: no cover - dependency missing
        raise GPUError(f"moderngl is not installed ({exc})") from None
    backend = backend or os.environ.get("DELTAFIELD_GL_BACKEND", "egl")
    try:
        ctx = moderngl.create_standalone_context(require=REQUIRED_GL, backend=backend)
    except Exception as exc:
        text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        offered = _offered_version(moderngl, backend)
        if offered is not None:
            raise GPUError(f"OpenGL 4.3 (compute shaders) is required, the driver offers {offered}") from None
        raise GPUError(f"no usable OpenGL context through {backend.upper()} ({text}); "
                       f"install Mesa's EGL (libegl1, libgl1-mesa-dri) or a GPU driver") from None
    if ctx.version_code < REQUIRED_GL:
        version = ctx.version_code
        ctx.release()
        raise GPUError(f"OpenGL 4.3 is required, the driver offers {version // 100}.{version % 100 // 10}")
    return ctx


def _offered_version(moderngl, backend: str) -> str | None:
    """The GL version a context without the 4.3 requirement gets, if any."""
    try:
        ctx = moderngl.create_standalone_context(backend=backend)
    except Exception:
        return None
    try:
        return f"{ctx.info['GL_VERSION']} ({ctx.info['GL_RENDERER']})"
    finally:
        ctx.release()


def activate(ctx) -> None:
    """Make ``ctx`` current (a process may hold several, e.g. tests and commands
    run in-process). moderngl has no make-current call: entering a context makes
    it current, and on EGL leaving it makes *no* context current, so we enter
    and never leave."""
    ctx.__enter__()


def park(ctx) -> None:
    """Bind a framebuffer the context owns. Whoever deletes a framebuffer (a
    renderer's release, a temporary target) parks first: moderngl re-binds the
    current framebuffer after making a new one, and re-binding a deleted one
    raises GL_INVALID_OPERATION at the next GL call."""
    extra = shared_objects(ctx)
    if "parking_fbo" not in extra:
        extra["parking_fbo"] = ctx.framebuffer(color_attachments=[ctx.texture((1, 1), 4)])
    extra["parking_fbo"].use()


def shared_objects(ctx) -> dict:
    """Objects made once per context and shared by every renderer on it
    (compiled passes, the parking framebuffer)."""
    if not isinstance(ctx.extra, dict):
        ctx.extra = {}
    return ctx.extra


def renderer_string(ctx) -> str:
    return f"{ctx.info['GL_RENDERER']} ({ctx.info['GL_VERSION']})"


def check_gl_error(ctx, where: str) -> None:
    err = ctx.error
    if err != "GL_NO_ERROR":
        raise RuntimeError(f"OpenGL error {err} after {where}")


# The limits that bound a 2D target's side: a texture's, a renderbuffer's, a framebuffer's, the viewport's.
TWO_D_LIMITS = ("GL_MAX_TEXTURE_SIZE", "GL_MAX_RENDERBUFFER_SIZE", "GL_MAX_FRAMEBUFFER_WIDTH",
                "GL_MAX_FRAMEBUFFER_HEIGHT")


def sides_2d(info: dict) -> dict[str, int]:
    """The largest side each 2D limit of ``info`` (a context's ``info``) allows (the viewport's: the smaller of its two)."""
    sides = {k: int(info[k]) for k in TWO_D_LIMITS if info.get(k)}
    if info.get("GL_MAX_VIEWPORT_DIMS"):
        sides["GL_MAX_VIEWPORT_DIMS"] = min(int(v) for v in info["GL_MAX_VIEWPORT_DIMS"])
    return sides


def in_context(method):
    """A method of an object holding ``self.ctx`` run with that context current (a process may hold several)."""
    import functools

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        activate(self.ctx)
        return method(self, *args, **kwargs)
    return wrapper
