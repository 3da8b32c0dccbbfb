"""Humans that are not our model: navground's ORCA, HL and SocialForce agents (Guzzi et al., navground
0.7, a C++ core with Python bindings) in a circle crossing, navground's Cross and its Corridor.

Positions in m, velocities in m/s, one step every `dt` s (navground integrates the agents' commands over
the same dt: its agents decide every step, control_period 0). The people are holonomic (navground's Omni
kinematics, max speed v_pref), radius 0.3 m, v_pref 1 m/s, sensing everything within 10 m (navground's
Bounded state estimation).

- circle (CrowdNav's circle crossing, Chen et al., ICRA 2019): `people` on a 4 m circle, each at a
  uniform angle plus a uniform +-v_pref/2 m offset per axis, walking to the point opposite its start;
  no start closer to another's start or goal, or to the robot's start or goal, than the bodies plus
  CrowdNav's 0.2 m discomfort distance (CrowdNav's rule; it leaves room for about 13 people on the
  4 m circle: a person it cannot place in 1000 draws is kept off the others' starts only, so that 20
  fit). The robot crosses the diameter from (0, -4) to (0, 4).
  We place the people as CrowdNav does rather than with navground's Antipodal scenario, which spaces
  them evenly (symmetric ORCA crowds then lock at the centre) and cannot keep them off the robot's line.
  `motion` says what they do:
    "cross"  walk to the antipode and stand there (CrowdNav: they stay as obstacles; navground idles
             an agent at its goal, so a person standing there no longer sidesteps anybody);
    "stop"   the same, but each halts on the way at a uniform 30-70 % of its route (near the centre,
             in the robot's lane) for a uniform 2-6 s;
    "wander" walk from one uniform point of the disc to the next (30 drawn up front), pausing a
             uniform 0-2 s at each; never done.
  The scenario names "circle-stop" and "circle-wander" are the circle with that motion.
- cross (navground's Cross, side 8 m): people start anywhere in the 8 m square and walk back and forth
  between two opposite targets on its sides (half along x, half along y); the robot crosses the square
  on its diagonal, from (-4.5, -4.5) to (4.5, 4.5).
- corridor (navground's Corridor, 20 m long, 3 m wide, periodic along x, walls at y = 0 and 3):
  people walk along it in both directions; the robot from (4, 1.5) to (16, 1.5). A person who crosses
  the periodic end leaves, and enters at the other end as a new person (a new id); the robot is seen at
  its own position only, at least 4 m from either end.

People never start within 1 m of the robot's start (a draw that puts one there is drawn again from the
next seed of the episode's SeedSequence). With `robot_visible` the robot is an agent in navground's
world that people sense like anyone else (ORCA treats it as a reciprocating agent); without, it is not
in their world at all, the episode is computed ahead of the robot and `future` is exact. With a visible
robot, `future` replays the episode from its start with the robot's states so far and then the robot
at its last velocity (exact for a robot that keeps it; it costs a replay of the episode so far).
"""

from __future__ import annotations

import numpy as np

from sfmnn.errors import InputError
from sfmnn.navigate.human_sources import SimulatedHumans, draw_seed, positive, whole
from sfmnn.navigate.humans import Episode

SCENARIOS = ("circle", "cross", "corridor")
ALIASES = {"circle-stop": ("circle", "stop"), "circle-wander": ("circle", "wander")}
BEHAVIOURS = {"orca": "ORCA", "hl": "HL", "sfm": "SocialForce"}
MOTIONS = ("cross", "stop", "wander")
CIRCLE_RADIUS = 4.0  # m (CrowdNav)
DISCOMFORT = 0.2  # m, CrowdNav's discomfort distance between placed bodies
CROSS_SIDE = 8.0  # m
CORRIDOR_LENGTH, CORRIDOR_WIDTH = 20.0, 3.0  # m
SENSING = 10.0  # m, what a person perceives (CrowdNav's ORCA neighbour distance)
TOLERANCE = 0.1  # m, a goal counts as reached this close
START_CLEARANCE = 1.0  # m: nobody starts closer to the robot's start
DRAWS = 100  # draws of a scenario before giving up on the clearance


def _navground():
    try:
        from navground import core, sim
    except ImportError:
        raise InputError("navground is not installed: pip install -e .[navigate]") from None
    return core, sim


class _Run:
    """One navground world played step by step: the people, the robot agent (visible robots only),
    and the ids of the frames (a corridor person who wraps around gets a new one)."""

    def __init__(self, world, people: list, robot, dt: float, period: float | None):
        self.world, self.people, self.robot, self.dt, self.period = world, people, robot, dt, period
        self.ids = np.arange(len(people))
        self.positions = self._positions()

    def _positions(self) -> np.ndarray:
        return np.array([a.position for a in self.people], dtype=np.float64).reshape(-1, 2)

    def frame(self) -> tuple[tuple, np.ndarray, np.ndarray]:
        velocities = np.array([a.velocity for a in self.people], dtype=np.float64).reshape(-1, 2)
        return tuple(int(i) for i in self.ids), self.positions.copy(), velocities

    def advance(self, robot_position, robot_velocity) -> None:
        if self.robot is not None:  # placed where step() says, moving as it says
            self.robot.position = np.asarray(robot_position, np.float64)
            self.robot.velocity = np.asarray(robot_velocity, np.float64)
        self.world.update(self.dt)
        after = self._positions()
        if self.period is not None:  # wrapped around the periodic corridor: a new person
            self.ids = np.where(np.abs(after[:, 0] - self.positions[:, 0]) > self.period / 2, self.ids + len(self.people), self.ids)
        self.positions = after


class NavgroundHumans(SimulatedHumans):
    """navground's people for closed-loop episodes (the Humans protocol; the module docstring gives the
    scenarios and their sources).

    scenario: "circle", "cross", "corridor" (or "circle-stop", "circle-wander"); behaviour: "orca",
    "hl", "sfm" (navground's ORCA, HL, SocialForce); people >= 1; robot_visible: whether people sense
    the robot; robot_speed: m/s, sets the time limit (3 times the straight line's time, at least
    CrowdNav's 25 s); dt: s. motion: the circle's "cross", "stop" or "wander" (module docstring);
    v_pref: m/s, the people's preferred (and top) speed; radius: m, people's and the robot's.
    """

    def __init__(self, scenario: str, behaviour: str, people: int, robot_visible: bool, robot_speed: float, dt: float = 0.1, *,
                 motion: str = "cross", v_pref: float = 1.0, radius: float = 0.3):
        if scenario in ALIASES:
            if motion != "cross":
                raise InputError(f"scenario {scenario} already says its motion; got motion {motion!r} too")
            scenario, motion = ALIASES[scenario]
        if scenario not in SCENARIOS:
            raise InputError(f"unknown navground scenario {scenario!r}: use one of {', '.join(SCENARIOS + tuple(ALIASES))}")
        if behaviour not in BEHAVIOURS:
            raise InputError(f"unknown navground behaviour {behaviour!r}: use one of {', '.join(BEHAVIOURS)}")
        if motion not in MOTIONS:
            raise InputError(f"unknown motion {motion!r}: use one of {', '.join(MOTIONS)}")
        if motion != "cross" and scenario != "circle":
            raise InputError(f"motion {motion!r} is for the circle; the {scenario} has its own (use motion 'cross')")
        self.scenario, self.behaviour, self.motion, self.people = scenario, behaviour, motion, whole("people", people, 1)
        self.robot_visible = bool(robot_visible)
        self.robot_speed, self.dt = positive("robot_speed (m/s)", robot_speed), positive("dt (s)", dt)
        self.v_pref, self.radius = positive("v_pref (m/s)", v_pref), positive("radius (m)", radius)
        _navground()  # refuse now, before any episode

    # --- the scenarios -------------------------------------------------------------------------------

    def _agent(self, position, waypoints, *, loop: bool = False, wait_times=(), tolerance: float = TOLERANCE):
        core, sim = _navground()
        behaviour = core.Behavior.make_type(BEHAVIOURS[self.behaviour])
        behaviour.optimal_speed = self.v_pref
        behaviour.horizon = SENSING
        if self.behaviour == "orca":  # CrowdNav's ORCA humans: time horizons 5 s
            behaviour.time_horizon = behaviour.static_time_horizon = 5.0
        task = sim.tasks.WaypointsTask(waypoints=[tuple(map(float, w)) for w in waypoints], loop=loop, tolerance=tolerance,
                                       wait_times=[float(t) for t in wait_times])
        agent = sim.Agent(radius=self.radius, behavior=behaviour, kinematics=core.kinematics.OmnidirectionalKinematics(max_speed=self.v_pref),
                          task=task, state_estimations=[sim.state_estimations.BoundedStateEstimation(range=SENSING)], control_period=0.0)
        heading = np.asarray(waypoints[0], float) - np.asarray(position, float)
        agent.pose = core.Pose2(tuple(map(float, position)), float(np.arctan2(heading[1], heading[0])))
        return agent

    def _circle(self, rng: np.random.Generator, start, goal) -> list:
        """CrowdNav's circle crossing draw, then each person's route for the motion: [(start, waypoints,
        wait times)]."""
        placed = np.zeros((0, 2))
        spacing = 2 * self.radius + DISCOMFORT
        for _ in range(self.people):
            for tries in range(2000):
                angle = rng.random() * 2 * np.pi
                p = CIRCLE_RADIUS * np.array([np.cos(angle), np.sin(angle)]) + (rng.random(2) - 0.5) * self.v_pref
                others = np.concatenate([placed, -placed if tries < 1000 else np.zeros((0, 2)), [start, goal]])  # then only the starts
                if np.all(np.linalg.norm(p - others, axis=-1) >= spacing):
                    placed = np.concatenate([placed, p[None]])
                    break
            else:
                raise InputError(f"{self.people} people do not fit the {CIRCLE_RADIUS:g} m circle {spacing:g} m apart; use fewer")
        routes = []
        for p in placed:
            if self.motion == "cross":
                routes.append((p, [-p], []))
            elif self.motion == "stop":
                halt, wait = p + (-p - p) * rng.uniform(0.3, 0.7), rng.uniform(2.0, 6.0)
                routes.append((p, [halt, -p], [0.0, wait]))
            else:
                r, a = CIRCLE_RADIUS * np.sqrt(rng.random(30)), rng.random(30) * 2 * np.pi
                routes.append((p, list(np.stack([r * np.cos(a), r * np.sin(a)], -1)), list(rng.uniform(0.0, 2.0, 30))))
        return routes

    def _scenario_people(self, seed: int, world) -> list:
        """navground's own Cross or Corridor scenario, initialised from seed, with our people."""
        _, sim = _navground()
        if self.scenario == "cross":
            scenario = sim.scenarios.CrossScenario(side=CROSS_SIDE, tolerance=0.25)
        else:
            scenario = sim.scenarios.CorridorScenario(width=CORRIDOR_WIDTH, length=CORRIDOR_LENGTH, bidirectional=True)
        for _ in range(self.people):  # the scenario gives them their positions and tasks
            world.add_agent(self._agent((0.0, 0.0), [(1.0, 0.0)]))
        scenario.init_world(world, seed=seed)
        for agent in world.agents:
            agent.control_period = 0.0
        return list(world.agents)

    def _world(self, draw: int, routes):
        """(navground's world, its people) from a draw seed (Cross, Corridor) or the circle's routes."""
        _, sim = _navground()
        world = sim.World()
        if routes is None:
            return world, self._scenario_people(draw, world)
        people = [self._agent(p, waypoints, wait_times=waits) for p, waypoints, waits in routes]
        for agent in people:
            world.add_agent(agent)
        return world, people

    def _build(self, seed: int, found=None) -> tuple[_Run, Episode, tuple]:
        """(the episode's run at its start, the Episode, (draw seed, routes): what rebuilds it quickly)."""
        _, sim = _navground()
        start, goal, walls, period = self._geometry()
        for attempt in range(DRAWS if found is None else 1):
            if found is None:
                draw = draw_seed(seed, attempt)
                routes = self._circle(np.random.default_rng(draw), start, goal) if self.scenario == "circle" else None
            else:
                draw, routes = found
            world, people = self._world(draw, routes)
            where = np.array([a.position for a in people], np.float64).reshape(-1, 2)
            if found is not None or np.all(np.linalg.norm(where - start, axis=-1) >= START_CLEARANCE):
                break
        else:
            raise InputError(f"{self.people} people leave no room {START_CLEARANCE:g} m around the robot's start in the {self.scenario}; use fewer")
        robot = None
        if self.robot_visible:  # an agent without behaviour: it goes where step() puts it
            robot = sim.Agent(radius=self.radius)
            robot.position = tuple(map(float, start))
            world.add_agent(robot)
        distance = float(np.linalg.norm(goal - start))
        name = self.scenario if self.motion == "cross" else f"{self.scenario}-{self.motion}"
        episode = Episode(f"{name}-{self.behaviour}", start, goal, walls, max(25.0, 3 * distance / self.robot_speed),
                          robot_radius=self.radius, person_radius=self.radius)
        return _Run(world, people, robot, self.dt, period), episode, (draw, routes)

    def _geometry(self):
        """(robot start, goal (2,) m, walls (W, 4) m, the periodic length or None)."""
        if self.scenario == "circle":
            return np.array([0.0, -CIRCLE_RADIUS]), np.array([0.0, CIRCLE_RADIUS]), np.zeros((0, 4)), None
        if self.scenario == "cross":
            h = CROSS_SIDE / 2 + 0.5
            return np.array([-h, -h]), np.array([h, h]), np.zeros((0, 4)), None
        y = CORRIDOR_WIDTH / 2
        walls = np.array([[-CORRIDOR_LENGTH, 0.0, 2 * CORRIDOR_LENGTH, 0.0],
                          [-CORRIDOR_LENGTH, CORRIDOR_WIDTH, 2 * CORRIDOR_LENGTH, CORRIDOR_WIDTH]])  # navground's
        return np.array([4.0, y]), np.array([CORRIDOR_LENGTH - 4.0, y]), walls, CORRIDOR_LENGTH

    # --- SimulatedHumans' hooks ---------------------------------------------------------------------

    def _start(self, seed: int) -> tuple[Episode, tuple]:
        self._seed = seed
        self._run, episode, self._found = self._build(seed)
        return episode, self._run.frame()

    def _advance(self, robot_position, robot_velocity) -> tuple:
        self._run.advance(robot_position, robot_velocity)
        return self._run.frame()

    def _visible_future(self, robot_position, robot_velocity, steps: int) -> list:
        run, _, _ = self._build(self._seed, self._found)  # navground's world cannot be copied: the episode replayed
        for p, v in self._history:
            run.advance(p, v)
        frames = []
        for j in range(steps):
            run.advance(robot_position + robot_velocity * self.dt * j, robot_velocity)
            frames.append(run.frame())
        return frames

    def _radii(self, ids) -> np.ndarray:
        return np.full(len(ids), self.radius)


__all__ = ["BEHAVIOURS", "MOTIONS", "NavgroundHumans", "SCENARIOS"]
