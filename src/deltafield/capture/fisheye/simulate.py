"""Simulated probe photos: an equirectangular environment seen through a probe mapping."""

from __future__ import annotations

import math

import numpy as np

from .mapping import ProbeMapping, rotation_about_up
from .solid_angle import CHUNK_POINTS


def sample_latlong(env_rgb: np.ndarray, dir_world: np.ndarray, env_rotate_deg: float = 0.0) -> np.ndarray:
    """Radiance of an equirectangular image towards world directions, exactly SCHEMA.md's
    environment lookup: bilinear, columns wrapping, rows clamped."""
    env = np.asarray(env_rgb)
    h, w = env.shape[:2]
    # d_env = Ry(a)^T d, written for row vectors.
    d_env = np.asarray(dir_world, dtype=np.float64) @ rotation_about_up(env_rotate_deg)
    phi = np.mod(np.arctan2(d_env[..., 0], -d_env[..., 2]), 2.0 * math.pi)
    theta = np.arccos(np.clip(d_env[..., 1], -1.0, 1.0))
    x = phi / (2.0 * math.pi) * w - 0.5
    y = np.clip(theta / math.pi * (h - 1), 0.0, h - 1)
    x0 = np.floor(x)
    y0 = np.minimum(np.floor(y), h - 2)
    fx = (x - x0)[..., None]
    fy = (y - y0)[..., None]
    x0 = x0.astype(np.int64) % w
    x1 = (x0 + 1) % w
    y0 = y0.astype(np.int64)
    y1 = y0 + 1
    top = env[y0, x0] * (1.0 - fx) + env[y0, x1] * fx
    bottom = env[y1, x0] * (1.0 - fx) + env[y1, x1] * fx
    return top * (1.0 - fy) + bottom * fy


def simulate_probe(env_rgb: np.ndarray, mapping: ProbeMapping, supersample: int = 5, env_rotate_deg: float = 0.0) -> np.ndarray:
    """Render an equirectangular environment (world frame, optionally rotated as SCHEMA.md's
    ``rotation_deg``) through ``mapping``: what that lens would photograph.

    Each pixel averages ``supersample`` x ``supersample`` bilinear lookups (inverse
    mapping) spread over its area. Points past the image circle take the circle's edge,
    so pixels on the rim hold rim radiance; pixels wholly outside the circle are 0, as a
    real fisheye photo is black there. Returns float32 (H, W, 3) linear radiance.
    """
    env = np.asarray(env_rgb, dtype=np.float64)
    if env.ndim != 3 or env.shape[2] != 3 or env.shape[0] < 2:
        raise ValueError("env_rgb must be an (H>=2, W, 3) equirectangular image")
    w, h, n = mapping.width, mapping.height, int(supersample)
    offsets = (np.arange(n) + 0.5) / n - 0.5
    out = np.zeros((h, w, 3))
    rows_per_chunk = max(1, CHUNK_POINTS // (w * n * n))
    for r0 in range(0, h, rows_per_chunk):
        r1 = min(h, r0 + rows_per_chunk)
        vs = (np.arange(r0, r1)[:, None] + offsets[None, :]).ravel()
        us = (np.arange(w)[:, None] + offsets[None, :]).ravel()
        uu, vv = np.meshgrid(us, vs)
        d_world, _ = mapping.pixel_to_world(uu, vv)
        radiance = sample_latlong(env, d_world, env_rotate_deg)
        out[r0:r1] = radiance.reshape(r1 - r0, n, w, n, 3).mean(axis=(1, 3))
    if not mapping.is_latlong:
        # A pixel is lit when any point of an (n+1)^2 grid over it, corners included, is
        # inside the circle: the same corner test that gives it solid angle when sampled.
        grid = np.arange(n + 1) / n - 0.5
        uu, vv = np.meshgrid((np.arange(w)[:, None] + grid).ravel(), (np.arange(h)[:, None] + grid).ravel())
        _, inside = mapping.pixel_to_local(uu, vv)
        lit = inside.reshape(h, n + 1, w, n + 1).any(axis=(1, 3))
        out[~lit] = 0.0
    return out.astype(np.float32)
