"""Pictures of the arm's motion in the MuJoCo run (issue 34 item 4, docs/mujoco.md "The run
folder"): MuJoCo's own offscreen rendering where the machine has an OpenGL context for it
(EGL or OSMesa), and everywhere a strip of the arm's skeleton (the link frames' origins, from
MuJoCo's forward kinematics) at a few instants of the run, drawn with matplotlib.

mujoco is the optional ``mujoco`` extra, imported by the functions that need it.
"""

from __future__ import annotations

import ctypes.util
import gc
import os
import sys
import warnings
from pathlib import Path

import numpy as np

from ..io.outputs import save_figure
from .plotting import pyplot

__all__ = ["STRIP_FRAMES", "choose_gl_backend", "skeletons", "skeleton_strip", "render_frames"]

#: The instants of the strip and of the rendered frames: this many, evenly over the run.
STRIP_FRAMES = 6


def choose_gl_backend() -> str:
    """``MUJOCO_GL`` for this process unless the user set it: osmesa where libOSMesa is
    installed (it needs no device), else egl.  It takes effect only before mujoco and PyOpenGL
    are first imported (they fix their platform then): ``fjrm-cg mujoco`` calls it first."""
    return os.environ.setdefault("MUJOCO_GL", "osmesa" if ctypes.util.find_library("OSMesa") else "egl")


def _link_bodies(m, links: tuple[str, ...]) -> list[int]:
    import mujoco  # the optional mujoco extra
    return [int(m.jnt_bodyid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]) for name in links]


def skeletons(model_xml: str, links: tuple[str, ...], t: np.ndarray, q: np.ndarray,
              count: int = STRIP_FRAMES) -> tuple[np.ndarray, np.ndarray]:
    """(times (count,), points (count, n + 1, 3)): at ``count`` rows evenly over the run, the
    base and each link joint's body origin [m] in the world, by MuJoCo's forward kinematics of
    the link angles ``q`` (rows, n) (the rotors do not move the links)."""
    import mujoco  # the optional mujoco extra
    m = mujoco.MjModel.from_xml_string(model_xml)
    d = mujoco.MjData(m)
    bodies = _link_bodies(m, links)
    adr = [int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]) for name in links]
    rows = np.unique(np.linspace(0, len(t) - 1, count).round().astype(int))
    points = []
    for r in rows:
        d.qpos[:] = 0.0
        d.qpos[adr] = q[r]
        mujoco.mj_kinematics(m, d)
        base = d.xpos[int(m.body_parentid[bodies[0]])].copy()
        points.append(np.vstack([base, d.xpos[bodies]]))
    return t[rows], np.asarray(points)


def skeleton_strip(times: np.ndarray, points: np.ndarray, path: Path, title: str) -> Path:
    """The skeletons side by side, each seen along the world axis the arm moves least in."""
    plt = pyplot()
    spread = np.ptp(points.reshape(-1, 3), axis=0)
    axes = np.sort(np.argsort(spread)[1:])          # the two axes of largest extent
    names = "xyz"
    lo, hi = points[..., axes].min(axis=(0, 1)), points[..., axes].max(axis=(0, 1))
    pad = 0.08 * max(float(np.max(hi - lo)), 1e-9)
    fig, row = plt.subplots(1, len(times), figsize=(2.2 * len(times), 2.6), sharex=True, sharey=True)
    for ax, tk, p in zip(np.atleast_1d(row), times, points):
        ax.plot(p[:, axes[0]], p[:, axes[1]], "-o", color="#1f77b4", lw=2, markersize=3.5)
        ax.plot(p[0, axes[0]], p[0, axes[1]], "s", color="k", markersize=5)
        ax.set_title(f"t = {tk:.3g} s", fontsize=8)
        ax.set_aspect("equal")
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_xlabel(f"{names[axes[0]]} [m]", fontsize=7)
        ax.tick_params(labelsize=6)
    np.atleast_1d(row)[0].set_ylabel(f"{names[axes[1]]} [m]", fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return save_figure(fig, path)


def render_frames(model_xml: str, links: tuple[str, ...], t: np.ndarray, q: np.ndarray, path: Path,
                  count: int = STRIP_FRAMES) -> tuple[Path | None, str]:
    """MuJoCo's offscreen rendering of ``count`` instants side by side in one PNG at ``path``:
    (the file, "") where an OpenGL context can be made (``MUJOCO_GL`` egl or osmesa; by default
    osmesa where libOSMesa is installed, else egl), else (None, the one-line reason)."""
    choose_gl_backend()
    import mujoco  # the optional mujoco extra
    m = mujoco.MjModel.from_xml_string(model_xml)
    # a renderer that cannot get a context leaves objects whose finalizers fail again: their
    # "Exception ignored" reports are this same failure, said once below
    hook, sys.unraisablehook = sys.unraisablehook, lambda unraisable: None
    try:
        with warnings.catch_warnings():         # a windowing backend's (GLFW's) own complaints: the same failure
            warnings.simplefilter("ignore")
            renderer = mujoco.Renderer(m, 240, 320)
    except Exception as exc:        # any backend's failure: no context on this machine
        gc.collect()
        return None, (f"offscreen rendering unavailable (MUJOCO_GL={os.environ['MUJOCO_GL']}: "
                      f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else 'no OpenGL context'}); "
                      "the skeleton strip is drawn instead")
    finally:
        sys.unraisablehook = hook
    try:
        d = mujoco.MjData(m)
        adr = [int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]) for name in links]
        _, points = skeletons(model_xml, links, t, q, count)
        camera = mujoco.MjvCamera()         # the arm's span in view, seen from the side
        lo, hi = points.reshape(-1, 3).min(axis=0), points.reshape(-1, 3).max(axis=0)
        camera.lookat[:] = (lo + hi) / 2
        camera.distance = 2.0 * max(float(np.max(hi - lo)), 1e-3)
        camera.azimuth, camera.elevation = 90.0, -15.0
        images = []
        for r in np.unique(np.linspace(0, len(t) - 1, count).round().astype(int)):
            d.qpos[:] = 0.0
            d.qpos[adr] = q[r]
            mujoco.mj_forward(m, d)
            renderer.update_scene(d, camera=camera)
            images.append(renderer.render())
    finally:
        renderer.close()
    plt = pyplot()
    fig = plt.figure(figsize=(3.2 * len(images), 2.4))
    for k, img in enumerate(images):
        ax = fig.add_subplot(1, len(images), k + 1)
        ax.imshow(img)
        ax.axis("off")
    return save_figure(fig, path), ""
