"""Trotting arenas: the paper's level terrain and the CSL treadmill-robot set-up (paper sections 1 and 3)."""

from __future__ import annotations

import numpy as np
from dm_control import composer

#: Ground friction: ASSUMED 1.0, between MATLAB's 0.8-0.9 and Gazebo's 1.2 (laelaps_params.md section 7).
GROUND_FRICTION = (1.0, 0.005, 0.0001)


def _add_visual_assets(mjcf_root):
    mjcf_root.visual.headlight.set_attributes(ambient=[.4, .4, .4], diffuse=[.8, .8, .8], specular=[.1, .1, .1])
    mjcf_root.visual.map.zfar = 50.0
    mjcf_root.asset.add("texture", name="skybox", type="skybox", builtin="gradient", rgb1=[.4, .6, .8],
                        rgb2=[0, 0, 0], width=200, height=200)
    texture = mjcf_root.asset.add("texture", name="grid", type="2d", builtin="checker", rgb1=[.2, .3, .4],
                                  rgb2=[.1, .2, .3], width=200, height=200, mark="edge", markrgb=[.8, .8, .8])
    return mjcf_root.asset.add("material", name="grid", texture=texture, texrepeat=[2, 2], texuniform=True,
                               reflectance=.2)


class _TrottingArena(composer.Arena):
    """Shared parts: light, sky, and the top camera looking down on the track."""

    def _add_top_camera(self, centre_x: float, height: float = 10.0, half_extent: float = 5.0):
        fovy = np.rad2deg(2 * np.arctan2(half_extent, height))
        self._top_camera = self._mjcf_root.worldbody.add("camera", name="top_camera", pos=[centre_x, 0, height],
                                                         quat=[1, 0, 0, 0], fovy=fovy)
        self._mjcf_root.worldbody.add("light", name="sun", pos=[0, 0, 6], dir=[0, 0, -1], directional=True,
                                      diffuse=[.5, .5, .5])

    @property
    def top_camera(self):
        return self._top_camera

    @property
    def tracking_camera(self):
        """The arena's named camera for rendering (the robot carries its own side and front trackers)."""
        return self._top_camera

    @property
    def surface_height(self) -> float:
        """Height of the walking surface above the world origin [m]."""
        return 0.0

    def belt_travel(self, physics) -> float:
        """Distance the ground surface has moved backward since the episode start [m] (0 on fixed ground)."""
        return 0.0

    def robot_on_track(self, physics, xy) -> bool:
        return True


class Floor(_TrottingArena):
    """Level terrain: an infinite plane with a 1 m checker, friction `GROUND_FRICTION`."""

    def _build(self, name: str = "floor", size=(20.0, 20.0)):
        super()._build(name=name)
        self._size = tuple(float(s) for s in size)
        material = _add_visual_assets(self._mjcf_root)
        self._ground_geom = self._mjcf_root.worldbody.add(
            "geom", type="plane", name="ground", material=material, size=list(self._size) + [0.25],
            friction=GROUND_FRICTION, contype=0, conaffinity=1)
        self._add_top_camera(centre_x=0.0, half_extent=max(self._size) / 2)

    @property
    def ground_geoms(self):
        return (self._ground_geom,)

    @property
    def size(self):
        return self._size


class Treadmill(_TrottingArena):
    """A lab treadmill: a belt that moves backward (-x) at `belt_speed` under the robot.

    The belt is a box on a slide joint with a very large armature (1e6 kg), so the feet's forces do not change its
    speed measurably; its velocity is set at every episode start and every agent step. The belt box is longer than
    the deck, and the Task-independent `after_step` hook moves it forward by a whole number of `wrap_length` when it
    has run far enough back: the belt's top is a uniform plane, so the shift is invisible to the contacts, and
    episodes of any length stay on belt.

    Dimensions (ASSUMED, BUILD_NOTES.md): deck 3.0 m long and 1.0 m wide, belt surface 0.10 m above the floor.
    """

    _BELT_ARMATURE = 1e6

    def _build(self, name: str = "treadmill", belt_speed: float = 0.15, deck_length: float = 3.0,
               deck_width: float = 1.0, deck_height: float = 0.10):
        super()._build(name=name)
        for label, value in (("belt_speed", belt_speed), ("deck_length", deck_length), ("deck_width", deck_width),
                             ("deck_height", deck_height)):
            if not np.isfinite(value) or (value <= 0 and label != "belt_speed") or (label == "belt_speed" and value < 0):
                raise ValueError(f"Treadmill {label}={value!r} must be finite and positive "
                                 f"({'>= 0' if label == 'belt_speed' else '> 0'})")
        self._belt_speed = float(belt_speed)
        self._deck_length = float(deck_length)
        self._deck_width = float(deck_width)
        self._deck_height = float(deck_height)
        self._wrap_length = 1.0
        material = _add_visual_assets(self._mjcf_root)
        self._mjcf_root.worldbody.add("geom", type="plane", name="ground", material=material, size=[20, 20, 0.25],
                                      friction=GROUND_FRICTION, contype=0, conaffinity=1)
        half_height = deck_height / 2
        # Static frame: visual side rails of the treadmill.
        for side, y in (("left", 1), ("right", -1)):
            self._mjcf_root.worldbody.add(
                "geom", type="box", name=f"rail_{side}", contype=0, conaffinity=0, rgba=[.3, .3, .3, 1],
                size=[deck_length / 2 + 0.1, 0.04, half_height + 0.01],
                pos=[0, y * (deck_width / 2 + 0.04), half_height + 0.01])
        self._belt_body = self._mjcf_root.worldbody.add("body", name="belt", pos=[0, 0, half_height])
        self._belt_joint = self._belt_body.add("joint", name="belt_slide", type="slide", axis=[1, 0, 0],
                                               armature=self._BELT_ARMATURE, damping=0, limited=False)
        belt_half_length = deck_length / 2 + 2 * self._wrap_length
        self._belt_geom = self._belt_body.add(
            "geom", type="box", name="belt", size=[belt_half_length, deck_width / 2, half_height],
            friction=GROUND_FRICTION, contype=0, conaffinity=1, rgba=[.12, .12, .12, 1], mass=1.0)
        # Stripes every 0.25 m make the belt's motion visible in renders.
        for i in range(int(2 * belt_half_length / 0.25)):
            self._belt_body.add("geom", type="box", name=f"stripe_{i}", contype=0, conaffinity=0, mass=0,
                                rgba=[.8, .8, .8, 1], size=[0.01, deck_width / 2 - 0.01, 0.0005],
                                pos=[-belt_half_length + 0.125 + 0.25 * i, 0, half_height])
        self._add_top_camera(centre_x=0.0, half_extent=deck_length / 2 + 0.5)
        self._wraps = 0

    @property
    def belt_speed(self) -> float:
        """Belt surface speed [m/s]; the surface moves toward -x."""
        return self._belt_speed

    @property
    def surface_height(self) -> float:
        """Height of the belt surface above the floor [m]."""
        return self._deck_height

    @property
    def deck_size(self):
        """(length, width) of the walkable deck [m]."""
        return self._deck_length, self._deck_width

    @property
    def belt_joint(self):
        return self._belt_joint

    @property
    def ground_geoms(self):
        return (self._belt_geom,)

    def initialize_episode(self, physics, random_state):
        belt = physics.bind(self._belt_joint)
        belt.qpos = 0.0
        belt.qvel = -self._belt_speed
        self._wraps = 0

    def before_step(self, physics, random_state):
        physics.bind(self._belt_joint).qvel = -self._belt_speed

    def after_step(self, physics, random_state):
        belt = physics.bind(self._belt_joint)
        if belt.qpos[0] < -self._wrap_length:
            belt.qpos = belt.qpos + self._wrap_length
            self._wraps += 1
            physics.forward()  # keep the legacy-step kinematics consistent with the moved belt

    def belt_travel(self, physics) -> float:
        return float(self._wraps * self._wrap_length - physics.bind(self._belt_joint).qpos[0])

    def robot_on_track(self, physics, xy) -> bool:
        """Whether a point (x, y) [m] lies over the deck."""
        x, y = xy
        return abs(x) <= self._deck_length / 2 and abs(y) <= self._deck_width / 2
