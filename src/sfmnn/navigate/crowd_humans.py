"""sfmnn's own crowds as the humans of closed-loop episodes: the walkers of `sfmnn simulate crowd`
(sfmnn.data.crowd: the social force model with walls, anisotropic repulsion and body contact, each
walker drawn with its own goal, v_d 1.0-1.6 m/s, tau, mass and radius 0.25-0.35 m, leaving the scene at
its goal), stepped one recording step (dt) at a time by the simulator's own step (sfmnn.data.crowd.record),
with the robot as an agent they avoid by sfmnn.world.robot's law (RobotAvoidance) when it is visible.

These people are our model's own world (the predictors are fitted to its physics), so they grade a
predictor more kindly than navground's or the recorded ones; they are the third source the issue asks for.

Layouts (sfmnn.world.crowds, default sizes) and the robot's crossing:
- corridor (20 m x 4 m, walls at y = 0 and 4; walkers bound east or west): the robot along it, (1, 2) -> (19, 2);
- crossing (4 m wide arms, 12 m long; flows west->east and south->north): the robot from the north arm
  to the south one, (0, 9) -> (0, -9), against the south->north flow and across the other;
- bottleneck (an 8 m room, a 1 m door at x = 0; everyone leaves through it): the robot leaves with
  them, (-7, 0) -> (3, 0);
- plaza (20 m square, random starts and goals): the robot across it, (2, 10) -> (18, 10).
Nobody starts within 1 m of the robot's start (a draw that puts one there is drawn again from the
next seed of the episode's SeedSequence).
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from sfmnn.data.crowd import CrowdConfig, draw_crowd, record, room_for, start_state
from sfmnn.errors import InputError
from sfmnn.navigate.human_sources import SimulatedHumans, draw_seed, positive, whole
from sfmnn.navigate.humans import Episode
from sfmnn.world.crowds import LAYOUTS, make_layout
from sfmnn.world.navigation import plan_goal
from sfmnn.world.robot import RobotAvoidance

CROSSINGS = {"corridor": ((1.0, 2.0), (19.0, 2.0)), "crossing": ((0.0, 9.0), (0.0, -9.0)),
             "bottleneck": ((-7.0, 0.0), (3.0, 0.0)), "plaza": ((2.0, 10.0), (18.0, 10.0))}  # robot start, goal (m)
START_CLEARANCE = 1.0  # m: nobody starts closer to the robot's start
DRAWS = 100  # draws of a crowd before giving up on the clearance


@partial(jax.jit, static_argnames=("cfg", "run_length"))
def _record(nav, plan, state, walkers, robot_position, robot_velocity, law, *, cfg: CrowdConfig, run_length: int):
    """One recording step of the crowd (sfmnn.data.crowd.record) from state, the robot at robot_position
    moving at robot_velocity, avoided by the law's terms: (the state after it, the longest neighbour run).
    One compiled program for both visibilities: an invisible robot's law has no strength."""
    after, _, run = record(nav, plan, state, walkers["goal"], walkers["v_d"], walkers["tau"], walkers["mass"], walkers["radius"], cfg,
                           run_length, (robot_position, robot_velocity, law))
    return after, run


class CrowdHumans(SimulatedHumans):
    """sfmnn's crowd walkers for closed-loop episodes (the Humans protocol; the module docstring gives the
    layouts and the robot's crossings).

    layout: "corridor", "crossing", "bottleneck", "plaza"; people >= 1 walkers; robot_visible: whether
    they avoid the robot (sfmnn.world.robot.RobotAvoidance's law, its defaults); dt: s, the recording
    step (the simulator integrates at dt / 10). robot_speed: m/s, sets the time limit (3 times the
    straight line's time, at least 25 s); robot_radius: m. Each walker has its own radius (Crowd.radii);
    Episode.person_radius is their mean, 0.3 m. A walker at its goal leaves (absent from the frames,
    NaN in the future).
    """

    def __init__(self, layout: str, people: int, robot_visible: bool, dt: float = 0.1, *, robot_speed: float = 1.0,
                 robot_radius: float = 0.3):
        if layout not in CROSSINGS:
            raise InputError(f"unknown crowd layout {layout!r}: use one of {', '.join(LAYOUTS)}")
        self.layout_name, self.people, self.robot_visible = layout, whole("people", people, 1), bool(robot_visible)
        self.dt, self.robot_speed = positive("dt (s)", dt), positive("robot_speed (m/s)", robot_speed)
        self.robot_radius = positive("robot_radius (m)", robot_radius)
        self.layout = make_layout(layout)
        self.cfg = CrowdConfig(peds=self.people, dt=self.dt)
        law = RobotAvoidance() if self.robot_visible else RobotAvoidance(strength_m_s2=0.0, obstacle_u0_m2_s2=0.0)  # unseen: no push, exactly
        self.law = law.terms(self.robot_radius)
        self.nav = self.layout.navigator()

    def _draw(self, seed: int) -> dict:
        start = np.asarray(CROSSINGS[self.layout_name][0])
        for attempt in range(DRAWS):
            walkers = draw_crowd(self.layout, CrowdConfig(peds=self.people, seed=draw_seed(seed, attempt)))
            if np.all(np.linalg.norm(walkers["start"] - start, axis=-1) >= START_CLEARANCE):
                return walkers
        raise InputError(f"{self.people} walkers leave no room {START_CLEARANCE:g} m around the robot's start in the {self.layout_name}; use fewer")

    # --- SimulatedHumans' hooks ---------------------------------------------------------------------

    def _start(self, seed: int) -> tuple[Episode, tuple]:
        walkers = self._draw(seed)
        self._walkers = {k: jnp.asarray(walkers[k], jnp.float32) for k in ("start", "goal", "v_d", "tau", "mass", "radius")}
        self._radius = np.asarray(walkers["radius"], np.float32).astype(np.float64)
        self._plan = plan_goal(self.nav, self._walkers["goal"])
        self._room = self.cfg.run_length
        start, goal = (np.asarray(x, np.float64) for x in CROSSINGS[self.layout_name])
        walls = np.asarray(self.layout.walls, np.float64).reshape(-1, 4)
        distance = float(np.linalg.norm(goal - start))
        episode = Episode(f"crowd-{self.layout_name}", start, goal, walls, max(25.0, 3 * distance / self.robot_speed),
                          robot_radius=self.robot_radius, person_radius=0.3)
        self._state = start_state(self.nav, self._walkers)  # the newest computed
        return episode, self._frame(self._state)

    def _advance(self, robot_position, robot_velocity) -> tuple:
        self._state = self._record(self._state, robot_position, robot_velocity)
        return self._frame(self._state)

    def _visible_future(self, robot_position, robot_velocity, steps: int) -> list:
        state, frames = self._state, []  # a copy: the state is immutable arrays
        for j in range(steps):
            state = self._record(state, robot_position + robot_velocity * self.dt * j, robot_velocity)
            frames.append(self._frame(state))
        return frames

    def _radii(self, ids) -> np.ndarray:
        return self._radius[list(ids)]

    def _record(self, state, robot_position, robot_velocity):
        """The state one recording step after state, the robot at robot_position moving on at
        robot_velocity through it."""
        p, v = jnp.asarray(robot_position, jnp.float32), jnp.asarray(robot_velocity, jnp.float32)
        while True:
            after, run = _record(self.nav, self._plan, state, self._walkers, p, v, self.law, cfg=self.cfg, run_length=self._room)
            grown = room_for(int(run), self._room, self.people, self.cfg.cutoff)
            if grown == self._room:
                return after
            self._room = grown  # the neighbour runs overflowed: this step again with more room

    def _frame(self, state) -> tuple[tuple, np.ndarray, np.ndarray]:
        """(ids, positions, velocities) of the walkers present in state (not yet at their goals)."""
        p, v, here = (np.asarray(x) for x in state)
        present = here & (np.linalg.norm(p - np.asarray(self._walkers["goal"]), axis=-1) >= self.cfg.goal_radius)
        ids = np.flatnonzero(present)
        return tuple(int(i) for i in ids), p[ids].astype(np.float64), v[ids].astype(np.float64)


__all__ = ["CROSSINGS", "CrowdHumans"]
