"""The model's cameras: the default one, their names, and a camera given by full name, short name or index.

A camera is a view of the model, fixed before anything is rendered; `episode.render_episode` resolves its `camera`
argument here (so a bad name fails before the episode runs) and the command resolves `--camera` here.
"""

from __future__ import annotations

from typing import List

import numpy as np

#: The default camera: the robot's side camera that tracks the trunk.
DEFAULT_CAMERA = "laelaps/tracking"


def camera_names(physics) -> List[str]:
    """The model's named cameras, in index order."""
    return [physics.model.id2name(i, "camera") for i in range(physics.model.ncam)]


def resolve_camera(physics, camera) -> str:
    """The full camera name for `camera` (a full name, a unique short name such as "tracking", or an index).

    Raises:
      ValueError: naming the bad camera and listing the valid names.
    """
    names = camera_names(physics)
    if isinstance(camera, str) and camera.strip().isdigit():  # "--camera 1" on the command line
        camera = int(camera)
    if isinstance(camera, (int, np.integer)) and not isinstance(camera, bool):
        if 0 <= camera < len(names):
            return names[camera]
    elif isinstance(camera, str):
        if camera in names:
            return camera
        short = [n for n in names if n.split("/")[-1] == camera]
        if len(short) == 1:
            return short[0]
    raise ValueError(f"unknown camera {camera!r}; valid cameras: {', '.join(names)}")
