"""Trotting arenas: the paper's level terrain and the CSL treadmill-robot set-up (paper sections 1 and 3).

The arena contract (`TrottingArena`), in the manner of dm_control's locomotion arenas: the Task asks the arena for
  * `ground_height(x, y)`: the height of the walking surface under a point [m] (spawning and the fall test use it);
  * `progress_offset(physics)`: how far the ground surface has carried the robot backward [m] (a treadmill's belt
    travel, 0 on fixed ground), added to the trunk's x so progress is measured relative to the surface;
  * `track_position(physics, xpos)`: the trunk's (progress, lateral) coordinates [m] along the walking surface
    (the default adds `progress_offset` to x; on a slope, progress is measured along the incline);
  * `inclination`: the mean surface's rise along +x [rad] (0 on level ground): the robot spawns pitched with it and
    the fall test measures pitch relative to it;
  * `on_track(physics, xy)`: whether the trunk is still over the walkable area;
  * `control_tick(physics)`: a hook at every 500 Hz control tick, for surfaces that move (the belt);
  * `regenerate(random_state)`: a new episode's geometry in the MJCF (called by `initialize_episode_mjcf`); an
    arena whose regeneration changes the MJCF says so with `recompile_on_regenerate`, and the environment then
    recompiles every episode;
  * `initialize_ground(physics, random_state)`: a new episode's ground written into the compiled model in place
    (no recompile), called by the task at the start of every episode, before it spawns the robot on the ground
    (composer calls `initialize_episode_mjcf` only before a compile).

Arenas: `Floor` (the paper's level ground), `Treadmill` (the CSL set-up), and beyond the paper `Slope` (an incline,
as in Mastrogeorgiou et al., IROS 2020) and `RoughFloor` (a heightfield redrawn every episode).
"""

from __future__ import annotations

from typing import Tuple

import mujoco
import numpy as np
from dm_control import composer

from laelaps_dmc.env import scene

#: Ground friction (sliding, torsional, rolling), from assets/scene.xml's floor: sliding 1.0 is ASSUMED, between
#: MATLAB's 0.8-0.9 and Gazebo's 1.2 (docs/sources.md, "Contact and ground").
GROUND_FRICTION = scene.ground_friction()
#: Treadmill belt speeds accepted [m/s]: Laelaps II trots at 0.2-0.5 m/s; above 2 m/s it could not keep up.
MAX_BELT_SPEED = 2.0
#: Steepest incline accepted by `Slope` [deg]: beyond the 15 deg of Mastrogeorgiou et al. (IROS 2020), well short of
#: the 45 deg where friction 1.0 can no longer hold a standing robot (tan 45 deg = 1).
MAX_SLOPE_DEG = 25.0
#: Largest `RoughFloor` amplitude accepted [m]: 2.5 times the planner's toe clearance b = 0.04 m.
MAX_ROUGH_AMPLITUDE = 0.10


def _add_visual_assets(mjcf_root):
    mjcf_root.visual.headlight.set_attributes(ambient=[.4, .4, .4], diffuse=[.8, .8, .8], specular=[.1, .1, .1])
    mjcf_root.visual.map.zfar = 50.0
    mjcf_root.asset.add("texture", name="skybox", type="skybox", builtin="gradient", rgb1=[.4, .6, .8],
                        rgb2=[0, 0, 0], width=200, height=200)
    texture = mjcf_root.asset.add("texture", name="grid", type="2d", builtin="checker", rgb1=[.2, .3, .4],
                                  rgb2=[.1, .2, .3], width=200, height=200, mark="edge", markrgb=[.8, .8, .8])
    return mjcf_root.asset.add("material", name="grid", texture=texture, texrepeat=[2, 2], texuniform=True,
                               reflectance=.2)


def _check_number(owner: str, name: str, value, low: float, high: float = np.inf, low_open: bool = False) -> float:
    """`value` as a float in [low, high] (or (low, high]); ValueError naming it and the range otherwise."""
    ok = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool) \
        and np.isfinite(value) and (value > low if low_open else value >= low) and value <= high
    if not ok:
        bracket = "(" if low_open else "["
        raise ValueError(f"{owner} {name}={value!r} must be a number in {bracket}{low:g}, {high:g}]")
    return float(value)


class TrottingArena(composer.Arena):
    """The arena contract of the trotting tasks (see the module docstring), with the shared light and top camera."""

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
    def ground_geoms(self):
        """The geoms the robot walks on."""
        raise NotImplementedError

    def ground_height(self, x: float, y: float) -> float:
        """Height of the walking surface under the point (x, y) [m], world frame."""
        return 0.0

    def progress_offset(self, physics) -> float:
        """Distance the ground surface has moved backward (-x) since the episode start [m]; 0 on fixed ground."""
        return 0.0

    @property
    def inclination(self) -> float:
        """Rise of the mean walking surface along +x [rad]; 0 on level ground, negative downhill."""
        return 0.0

    def track_position(self, physics, xpos) -> Tuple[float, float]:
        """The trunk position `xpos` (world, 3,) as (progress, lateral) [m] relative to the walking surface.

        Progress is x plus `progress_offset` (a belt's travel); y is lateral.
        """
        return float(xpos[0] + self.progress_offset(physics)), float(xpos[1])

    def on_track(self, physics, xy) -> bool:
        """Whether a point (x, y) [m] is over the walkable area."""
        return True

    def control_tick(self, physics) -> None:
        """Called at every control tick (500 Hz), before the tick's torques act; fixed ground does nothing."""

    @property
    def recompile_on_regenerate(self) -> bool:
        """Whether `regenerate` changes the MJCF, so the environment must recompile every episode."""
        return False

    def regenerate(self, random_state) -> None:
        """Draws a new episode's geometry from `random_state`; fixed arenas keep theirs."""

    def initialize_ground(self, physics, random_state) -> None:
        """Draws this episode's ground from `random_state` into the compiled model; fixed ground does nothing."""

    def initialize_episode_mjcf(self, random_state):
        self.regenerate(random_state)


class Floor(TrottingArena):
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


class Treadmill(TrottingArena):
    """A lab treadmill: a belt that moves backward (-x) at `belt_speed` under the robot.

    The belt is a box on a slide joint with a very large armature (1e6 kg), so the feet's forces do not change its
    speed measurably; its velocity is set at every episode start and every agent step. The belt box is longer than
    the deck by 2 `wrap_length` on each side, and at every control tick (2 ms) it is moved forward by `wrap_length`
    once it has run that far back: the belt's top is a uniform plane, so the shift is invisible to the contacts, and
    at any accepted speed (<= `MAX_BELT_SPEED`, 4 mm per tick) the belt never runs out from under the robot.

    With `belt_speed_change` > 0 the belt's speed changes within the episode: every `belt_speed_interval` seconds a
    new speed is drawn uniformly from [belt_speed - belt_speed_change, belt_speed + belt_speed_change] (at least 0)
    from the episode's random state and held (a step change, as a treadmill's operator turning the dial), so a gait
    must speed up and slow down to stay on the deck.

    Dimensions (ASSUMED, docs/sources.md, "Arenas"): deck 3.0 m long and 1.0 m wide, belt surface 0.10 m above the
    floor.
    """

    _BELT_ARMATURE = 1e6

    def _build(self, name: str = "treadmill", belt_speed: float = 0.25, deck_length: float = 3.0,
               deck_width: float = 1.0, deck_height: float = 0.10, belt_speed_change: float = 0.0,
               belt_speed_interval: float = 5.0):
        super()._build(name=name)
        self._belt_speed = _check_number("Treadmill", "belt_speed", belt_speed, 0.0, MAX_BELT_SPEED)
        self._speed_change = _check_number("Treadmill", "belt_speed_change", belt_speed_change, 0.0,
                                           MAX_BELT_SPEED - self._belt_speed)
        self._speed_interval = _check_number("Treadmill", "belt_speed_interval", belt_speed_interval, 0.0, 1e3,
                                             low_open=True)
        self._speed = self._belt_speed
        self._deck_length = _check_number("Treadmill", "deck_length", deck_length, 0.0, 20.0, low_open=True)
        self._deck_width = _check_number("Treadmill", "deck_width", deck_width, 0.0, 5.0, low_open=True)
        self._deck_height = _check_number("Treadmill", "deck_height", deck_height, 0.0, 1.0, low_open=True)
        self._wrap_length = 1.0
        self._build_deck()
        self._add_top_camera(centre_x=0.0, half_extent=self._deck_length / 2 + 0.5)
        self._wraps = 0

    def _build_deck(self):
        material = _add_visual_assets(self._mjcf_root)
        self._mjcf_root.worldbody.add("geom", type="plane", name="ground", material=material, size=[20, 20, 0.25],
                                      friction=GROUND_FRICTION, contype=0, conaffinity=1)
        length, width, half_height = self._deck_length, self._deck_width, self._deck_height / 2
        for side, y in (("left", 1), ("right", -1)):  # static frame: visual side rails
            self._mjcf_root.worldbody.add(
                "geom", type="box", name=f"rail_{side}", contype=0, conaffinity=0, rgba=[.3, .3, .3, 1],
                size=[length / 2 + 0.1, 0.04, half_height + 0.01], pos=[0, y * (width / 2 + 0.04), half_height + 0.01])
        self._belt_body = self._mjcf_root.worldbody.add("body", name="belt", pos=[0, 0, half_height])
        self._belt_joint = self._belt_body.add("joint", name="belt_slide", type="slide", axis=[1, 0, 0],
                                               armature=self._BELT_ARMATURE, damping=0, limited=False)
        belt_half_length = length / 2 + 2 * self._wrap_length
        self._belt_geom = self._belt_body.add(
            "geom", type="box", name="belt", size=[belt_half_length, width / 2, half_height],
            friction=GROUND_FRICTION, contype=0, conaffinity=1, rgba=[.12, .12, .12, 1], mass=1.0)
        # Stripes every 0.25 m make the belt's motion visible in renders.
        for i in range(int(2 * belt_half_length / 0.25)):
            self._belt_body.add("geom", type="box", name=f"stripe_{i}", contype=0, conaffinity=0, mass=0,
                                rgba=[.8, .8, .8, 1], size=[0.01, width / 2 - 0.01, 0.0005],
                                pos=[-belt_half_length + 0.125 + 0.25 * i, 0, half_height])

    @property
    def belt_speed(self) -> float:
        """Belt surface speed [m/s] at the episode start (the mean with `belt_speed_change`); it moves toward -x."""
        return self._belt_speed

    @property
    def current_belt_speed(self) -> float:
        """The belt's speed now [m/s]: `belt_speed`, or this interval's draw with `belt_speed_change`."""
        return self._speed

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

    def ground_height(self, x: float, y: float) -> float:
        """The belt surface's height [m] over the deck; the floor's (0) beside it."""
        on_deck = abs(x) <= self._deck_length / 2 and abs(y) <= self._deck_width / 2
        return self._deck_height if on_deck else 0.0

    def initialize_episode(self, physics, random_state):
        belt = physics.bind(self._belt_joint)
        belt.qpos = 0.0
        self._speed = self._belt_speed
        self._next_change = self._speed_interval
        belt.qvel = -self._speed
        self._wraps = 0

    def before_step(self, physics, random_state):
        if self._speed_change and physics.data.time >= self._next_change - 1e-9:
            b, c = self._belt_speed, self._speed_change
            self._speed = float(random_state.uniform(max(0.0, b - c), b + c))
            self._next_change += self._speed_interval
        physics.bind(self._belt_joint).qvel = -self._speed

    def control_tick(self, physics):
        belt = physics.bind(self._belt_joint)
        if belt.qpos[0] < -self._wrap_length:
            belt.qpos = belt.qpos + self._wrap_length
            self._wraps += 1
            physics.forward()  # contacts and kinematics of this tick see the moved belt

    def progress_offset(self, physics) -> float:
        """The belt's travel since the episode start [m]."""
        return float(self._wraps * self._wrap_length - physics.bind(self._belt_joint).qpos[0])

    def on_track(self, physics, xy) -> bool:
        """Whether a point (x, y) [m] lies over the deck."""
        x, y = xy
        return abs(x) <= self._deck_length / 2 and abs(y) <= self._deck_width / 2


class Slope(TrottingArena):
    """An incline through the origin that rises along +x at `slope` degrees (negative: downhill).

    The plane is the Floor's, rotated by -slope about y, so its normal is (-sin theta, 0, cos theta); its height is
    x tan(theta). Progress is measured along the incline: the trunk's projection onto the unit vector
    (cos theta, 0, sin theta) (`track_position`).

    Args:
      slope: inclination [deg] in [-`MAX_SLOPE_DEG`, `MAX_SLOPE_DEG`]; positive is uphill toward the goal (+x).
    """

    def _build(self, name: str = "slope", slope: float = 6.0, size=(20.0, 20.0)):
        super()._build(name=name)
        self._slope_deg = _check_number("Slope", "slope", slope, -MAX_SLOPE_DEG, MAX_SLOPE_DEG)
        self._theta = float(np.deg2rad(self._slope_deg))
        self._size = tuple(float(s) for s in size)
        material = _add_visual_assets(self._mjcf_root)
        self._ground_geom = self._mjcf_root.worldbody.add(
            "geom", type="plane", name="ground", material=material, size=list(self._size) + [0.25],
            quat=[np.cos(-self._theta / 2), 0, np.sin(-self._theta / 2), 0], friction=GROUND_FRICTION,
            contype=0, conaffinity=1)
        self._add_top_camera(centre_x=0.0, half_extent=max(self._size) / 2)

    @property
    def slope(self) -> float:
        """Inclination [deg], positive uphill along +x."""
        return self._slope_deg

    @property
    def inclination(self) -> float:
        return self._theta

    @property
    def ground_geoms(self):
        return (self._ground_geom,)

    def ground_height(self, x: float, y: float) -> float:
        return float(x * np.tan(self._theta))

    def track_position(self, physics, xpos) -> Tuple[float, float]:
        """(distance along the incline, lateral) [m]: the trunk projected onto the slope's direction."""
        return float(xpos[0] * np.cos(self._theta) + xpos[2] * np.sin(self._theta)), float(xpos[1])


class RoughFloor(TrottingArena):
    """Rough ground: a heightfield of smooth random bumps, redrawn every episode from the episode's random state.

    The heights are Gaussian noise low-pass filtered (a Gaussian kernel of `correlation_length` in the Fourier
    domain), scaled so the largest |height| is `amplitude`, and faded to 0 within `flat_radius` of the spawn point
    (the origin) over one more correlation length, so the home stance starts on level ground.

    The terrain is drawn and written into `physics.model.hfield_data` by `initialize_ground`, which the task calls
    at every episode start before spawning the robot, with no recompile: MuJoCo's collision reads the data at run
    time, and the new data is uploaded to a renderer's context when one exists. (A reset with a recompile costs
    ~40-50 ms, the in-place one ~4-5 ms, nearly all of it the draw; BUILD_NOTES.md.)

    Args:
      amplitude: largest |height| of the bumps [m], in (0, `MAX_ROUGH_AMPLITUDE`].
      correlation_length: width of the bumps' smoothing kernel [m], >= 2 grid cells.
      size: (length, width) of the field [m]; it spans x from -1 m (behind the spawn point) and |y| <= width / 2.
      resolution: grid spacing [m].
      flat_radius: radius of the level patch around the spawn point [m].
    """

    def _build(self, name: str = "rough", amplitude: float = 0.03, correlation_length: float = 0.15,
               size=(8.0, 4.0), resolution: float = 0.04, flat_radius: float = 0.5):
        super()._build(name=name)
        self._amplitude = _check_number("RoughFloor", "amplitude", amplitude, 0.0, MAX_ROUGH_AMPLITUDE,
                                        low_open=True)
        self._resolution = _check_number("RoughFloor", "resolution", resolution, 0.0, 0.5, low_open=True)
        self._correlation_length = _check_number("RoughFloor", "correlation_length", correlation_length,
                                                 2 * self._resolution, 2.0)
        self._flat_radius = _check_number("RoughFloor", "flat_radius", flat_radius, 0.0, 2.0)
        length, width = (_check_number("RoughFloor", f"size[{i}]", v, 2.0, 40.0) for i, v in enumerate(size))
        self._half = (length / 2, width / 2)
        self._centre_x = length / 2 - 1.0
        self._ncol = int(round(length / self._resolution)) + 1  # along x
        self._nrow = int(round(width / self._resolution)) + 1   # along y
        _add_visual_assets(self._mjcf_root)
        # Matte and lighter than the floor's checker, so the shading shows the relief.
        material = self._mjcf_root.asset.add("material", name="terrain", rgba=[.45, .5, .55, 1], reflectance=0)
        # Elevation data in [0, 1] scales to [0, 2 amplitude]; the geom sits amplitude lower, so heights lie in
        # [-amplitude, amplitude] around z = 0.
        self._hfield = self._mjcf_root.asset.add(
            "hfield", name="terrain", nrow=self._nrow, ncol=self._ncol,
            size=[self._half[0], self._half[1], 2 * self._amplitude, 0.1])
        self._ground_geom = self._mjcf_root.worldbody.add(
            "geom", type="hfield", name="ground", hfield=self._hfield, material=material,
            pos=[self._centre_x, 0, -self._amplitude], friction=GROUND_FRICTION, contype=0, conaffinity=1)
        self._add_top_camera(centre_x=self._centre_x, half_extent=self._half[0] + 0.5)
        self._heights = np.zeros((self._nrow, self._ncol))
        self._half_range = self._amplitude  # the heightfield spans [-half_range, half_range] around z = 0

    @property
    def amplitude(self) -> float:
        """Largest |height| of the terrain [m]."""
        return self._amplitude

    @property
    def ground_geoms(self):
        return (self._ground_geom,)

    @property
    def heights(self) -> np.ndarray:
        """(nrow, ncol) terrain heights [m] of this episode; row i at y = -width/2 + i * resolution, column j at
        x = -1 m + j * resolution."""
        return self._heights.copy()

    def draw_heights(self, random_state) -> None:
        """Draws this episode's heights from `random_state` (the same state gives the same terrain)."""
        self._heights = self._bumps(random_state, self._amplitude)

    def _bumps(self, random_state, amplitude: float) -> np.ndarray:
        """Smooth random bumps of largest |height| `amplitude` [m], faded to 0 around the spawn point."""
        noise = random_state.standard_normal((self._nrow, self._ncol))
        fy = np.fft.fftfreq(self._nrow, d=self._resolution)[:, None]
        fx = np.fft.rfftfreq(self._ncol, d=self._resolution)[None, :]
        kernel = np.exp(-0.5 * (2 * np.pi * self._correlation_length) ** 2 * (fx ** 2 + fy ** 2))
        field = np.fft.irfft2(np.fft.rfft2(noise) * kernel, s=noise.shape)
        field -= field.mean()
        field *= amplitude / np.max(np.abs(field))
        x, y = self._grid()
        r = np.hypot(x[None, :], y[:, None])
        ramp = np.clip((r - self._flat_radius) / self._correlation_length, 0.0, 1.0)
        return field * ramp * ramp * (3 - 2 * ramp)  # smoothstep: no kink at the patch's edge

    def _grid(self):
        x = self._centre_x - self._half[0] + self._resolution * np.arange(self._ncol)
        y = -self._half[1] + self._resolution * np.arange(self._nrow)
        return x, y

    def initialize_ground(self, physics, random_state):
        """Draws new heights (`draw_heights`) and writes them into the compiled heightfield."""
        self.draw_heights(random_state)
        hfield = physics.bind(self._hfield)
        start = int(physics.model.hfield_adr[hfield.element_id])
        data = (self._heights + self._half_range) / (2 * self._half_range)
        physics.model.hfield_data[start:start + data.size] = data.ravel()
        # A renderer keeps its own copy of the heightfield. `_contexts` (not `contexts`, which would create a GL
        # context at every reset of an unrendered environment) says whether one exists.
        if getattr(physics, "_contexts", None):
            with physics.contexts.gl.make_current() as ctx:
                ctx.call(mujoco.mjr_uploadHField, physics.model.ptr, physics.contexts.mujoco.ptr,
                         hfield.element_id)

    def ground_height(self, x: float, y: float) -> float:
        """Bilinear interpolation of the grid heights [m]; MuJoCo's triangles differ from it by well under a
        millimetre on bumps of `correlation_length` >= 2 cells."""
        x0 = self._centre_x - self._half[0]
        u = np.clip((x - x0) / self._resolution, 0, self._ncol - 1)
        v = np.clip((y + self._half[1]) / self._resolution, 0, self._nrow - 1)
        j, i = min(int(u), self._ncol - 2), min(int(v), self._nrow - 2)
        fu, fv = u - j, v - i
        h = self._heights
        below = (1 - fu) * h[i, j] + fu * h[i, j + 1]
        above = (1 - fu) * h[i + 1, j] + fu * h[i + 1, j + 1]
        return float((1 - fv) * below + fv * above)

    def on_track(self, physics, xy) -> bool:
        """Whether (x, y) [m] lies over the heightfield, 0.5 m clear of its edges (the legs reach 0.4 m)."""
        x, y = xy
        margin = 0.5
        return abs(x - self._centre_x) <= self._half[0] - margin and abs(y) <= self._half[1] - margin
