"""Offscreen rendering of the cell's cameras: colour and depth from one render pass.

MuJoCo's ``Renderer`` draws the scene twice for RGB + depth (once per buffer); on a CPU
OpenGL (EGL or OSMesa over Mesa's llvmpipe) that doubles the dominant cost of a recording.
Here one ``mjr_render`` fills both buffers and one ``mjr_readPixels`` reads them; depth is
converted from MuJoCo's reversed-Z buffer to metres along the optical axis (the formula
``mujoco.Renderer`` uses). Images come out top row first.
"""

from __future__ import annotations

import mujoco
import numpy as np

__all__ = ["CameraRenderer"]


class CameraRenderer:
    """Renders fixed cameras of ``model`` at ``width`` x ``height``."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int) -> None:
        self.model = model
        self.width, self.height = width, height
        self._gl = mujoco.GLContext(width, height)
        self._gl.make_current()
        self._scene = mujoco.MjvScene(model, maxgeom=2000)
        self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._context.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR  # reversed Z
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._rgb = np.empty((height, width, 3), dtype=np.uint8)
        self._depth = np.empty((height, width), dtype=np.float32)
        extent = model.stat.extent
        near = np.float32(model.vis.map.znear * extent)
        far = np.float32(model.vis.map.zfar * extent)
        c = -(far + near) / (far - near)
        d = -(np.float32(2) * far * near) / (far - near)
        self._c, self._d = np.float32(-0.5) * c - np.float32(0.5), np.float32(-0.5) * d

    def render(
        self, data: mujoco.MjData, camera: int, depth: bool = True
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """RGB (H, W, 3) uint8 and, with ``depth``, (H, W) float32 metres of camera id
        ``camera`` for the state in ``data`` (its kinematics must be current)."""
        self._gl.make_current()
        self._camera.fixedcamid = camera
        mujoco.mjv_updateScene(
            self.model,
            data,
            self._option,
            None,
            self._camera,
            mujoco.mjtCatBit.mjCAT_ALL,
            self._scene,
        )
        mujoco.mjr_render(self._rect, self._scene, self._context)
        mujoco.mjr_readPixels(self._rgb, self._depth if depth else None, self._rect, self._context)
        rgb = np.flipud(self._rgb).copy()
        if not depth:
            return rgb, None
        metres = self._d / (np.flipud(self._depth).astype(np.float64) + self._c)
        return rgb, metres.astype(np.float32)

    def close(self) -> None:
        if self._gl is not None:
            self._gl.make_current()
            self._context.free()
            self._gl.free()
            self._gl = None
