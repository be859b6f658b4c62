"""Offscreen video of a rollout: the side camera, written as mp4 (H.264) by imageio."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np
from dm_control.rl import control

from elegant_mj.errors import ConfigError
from elegant_mj.files import atomic_path

VIDEO_FPS = 30.0
VIDEO_SIZE = (360, 640)
"""(height, width) of video frames; both multiples of 8, within the model's offscreen buffer."""
VIDEO_CAMERA = "side"


class VideoRecorder:
    """Offscreen frames of the side camera every k physics steps, written as mp4 (H.264).

    k = round(1 / (30 fps * dt)); the file's frame rate is 1 / (k dt), so it plays in real time.
    """

    def __init__(self, env: control.Environment, path: str | Path) -> None:
        self.path = Path(path)
        if self.path.suffix.lower() != ".mp4":
            raise ConfigError(f"--video expects a .mp4 file name, got {str(path)!r}")
        try:
            import imageio.v2 as imageio
        except ImportError:
            raise ConfigError("--video needs imageio and imageio-ffmpeg "
                              "(pip install 'elegant-mj[video]')") from None
        self.physics = env.physics
        dt = self.physics.timestep()
        self.every = max(1, round(1.0 / (VIDEO_FPS * dt)))
        self.fps = 1.0 / (self.every * dt)
        self.frames = 0
        self._render()  # fail before the file exists if rendering is unavailable
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # Encoded beside the target and renamed over it when closed (files.atomic_path).
        self._file = contextlib.ExitStack()
        tmp = self._file.enter_context(atomic_path(self.path))
        try:
            # macro_block_size 8: 640 x 360 goes in as is instead of being resized to 368.
            self._writer = imageio.get_writer(str(tmp), fps=self.fps, codec="libx264",
                                              macro_block_size=8, quality=7)
        except (ImportError, RuntimeError, OSError) as exc:
            self._file.__exit__(type(exc), exc, exc.__traceback__)
            raise ConfigError(f"cannot write video {self.path}: {exc}") from None

    def _render(self) -> np.ndarray:
        h, w = VIDEO_SIZE
        try:
            return self.physics.render(height=h, width=w, camera_id=VIDEO_CAMERA)
        except Exception as exc:  # the GL stack raises many kinds; all mean "cannot render"
            backend = os.environ.get("MUJOCO_GL", "")
            raise ConfigError(
                f"offscreen rendering failed with MUJOCO_GL={backend} ({exc}); install the "
                "packages in .ci/apt-packages.txt, or try MUJOCO_GL=osmesa") from None

    def capture(self, step: int) -> None:
        """Call after reset (step 0) and after every physics step of the episode."""
        if step % self.every:
            return
        self._writer.append_data(self._render())
        self.frames += 1

    def close(self) -> None:
        self._writer.close()
        self._file.close()
