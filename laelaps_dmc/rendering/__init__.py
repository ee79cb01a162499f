"""Offscreen rendering of Laelaps episodes, the library side of `python -m laelaps_dmc.rollout`: `episode` runs one
episode under a policy and renders frames at a fixed frame rate from the 2 ms control ticks (`render_episode`,
`rollout`, `RolloutResult`); `cameras` names and resolves the model's cameras; `framebuffer` knows the largest
offscreen frame this OpenGL makes and grows the model's offscreen buffer to the frame size; `writers` turns frames
into a PNG strip, an MP4 or a GIF. `laelaps_dmc.rollout` is the command and re-exports these names. Importing the
package sets `MUJOCO_GL=egl` when unset, before dm_control picks a GL backend, so it renders with no display.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before dm_control picks a GL backend (glfw fails headless)
