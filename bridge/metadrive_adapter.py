"""The MetaDrive adapter of OGR-rs's simulator bridge (protocol: docs/SIMULATORS.md).

Run by `ogr` as a child process with `bridge/serve.py` appended (the request loop every
adapter shares): one JSON request per line on stdin, one reply per line on stdout;
anything else goes to stderr. For MetaDrive 0.3.0.1 (PyPI `metadrive-simulator`, the
last release whose wheel carries its assets: later ones download them from GitHub),
headless, physics by Bullet through Panda3D.

The road: MetaDrive's procedural map from a block file — its first block (`exit_length`
m) and one straight block, together OGR's length, OGR's lanes 3.5 m wide (MetaDrive also
builds the oncoming carriageway beyond a yellow line, with no traffic on it). The ego:
MetaDrive's default vehicle, placed where OGR's scenario starts it and driven by Bullet
from (steering, throttle/brake) in [-1, 1]. The traffic: `vehicles_count` of MetaDrive's
own vehicles with its IDM policy (lane changes included), placed ahead of the ego on
random lanes, their desired speeds from the task.

OGR's (acceleration, steering) become MetaDrive's action by inverting its vehicle
model: throttle u > 0 gives 4 · u · max_engine_force / mass of acceleration (its four
driven wheels), u < 0 a brake of |u| · max_brake_force, DECEL_PER_BRAKE m/s² per unit
(measured: Bullet's brake is an impulse, not a force), both linear and independent of
speed; the front-wheel angle gives OGR's yaw rate on MetaDrive's wheelbase (tan δ_m =
tan δ · L_m / L), over max_steering. OGR replans from the state MetaDrive answers every step, so the
inverse need not be exact; the state carries the acceleration Bullet produced.

Frames: OGR's is x along the road, y to its left, headings counter-clockwise. MetaDrive's
2D frame (its `position`, `heading_theta`) has y to the right with lane 0 leftmost, as
highway-env's: y and headings change sign here. Both start the road at x = 0.
"""

import math
import time

PROTOCOL = 1
SIMULATOR = "metadrive"

# MetaDrive's default vehicle decelerates 0.182 m/s² per unit of Bullet brake (measured,
# the same at 8 and 16 m/s: throttle -0.1 → brake 8.9 → -1.63 m/s²; its idle brake of 2
# at zero throttle → -0.36 m/s²).
DECEL_PER_BRAKE = 0.182
# Its physics step (s); one OGR step is dt / PHYSICS_STEP of them.
PHYSICS_STEP = 0.02
# The first block's length (m); MetaDrive needs at least 10.
FIRST_BLOCK_M = 50.0
# The longest straight block (m): MetaDrive's ray localisation finds no lane under a
# vehicle more than about 350 m into one straight block, so a long road is several.
STRAIGHT_MAX_M = 200.0
# Closest a placed vehicle starts to the ego (m, bumper to bumper about 10 m).
CLEAR_AHEAD_M = 15.0


def _imports():
    # Imported lazily so that a missing package is a clear error reply, not a crash.
    import numpy as np
    import metadrive
    from metadrive.envs import MetaDriveEnv
    from metadrive.policy.idm_policy import IDMPolicy

    return np, metadrive, MetaDriveEnv, IDMPolicy


class Adapter:
    """One MetaDrive engine (one per process: MetaDrive allows a single one), reset and
    stepped by OGR's requests."""

    def __init__(self):
        self.np, self.md, self.MetaDriveEnv, self.IDMPolicy = _imports()
        self.env = None
        self.road = None
        self.dt = 0.1
        self.wheelbase = 2.7
        self.last_speeds = {}

    # ---- requests -------------------------------------------------------------------

    def hello(self, msg):
        return {
            "simulator": SIMULATOR,
            "version": getattr(self.md, "__version__", None) or _version(),
            "protocol": PROTOCOL,
            "executors": ["continuous"],
            "maps": ["straight"],
            "reports": ["collision", "off_road", "reward", "reward_terms"],
            "signals": [
                {"name": "reward", "unit": "", "description": "MetaDrive's own reward of the step (MetaDriveEnv.reward_function: progress along the route, speed, and its crash and out-of-road penalties)."},
                {"name": "cost", "unit": "", "description": "MetaDrive's safety cost of the step (1 for a crash or leaving the road)."},
                {"name": "crash_vehicle", "unit": "", "description": "1 when the ego touched another vehicle (Bullet contact)."},
                {"name": "out_of_road", "unit": "", "description": "1 when the ego left its lanes or touched a continuous line."},
            ],
        }

    def reset(self, msg):
        road = msg["map"]
        if road.get("kind") != "straight":
            raise ValueError(f"map kind `{road.get('kind')}` is not one this adapter builds (straight)")
        executor = msg.get("executor", "continuous")
        if executor != "continuous":
            raise ValueError(f"executor `{executor}` is not one this adapter offers (continuous)")
        self.dt = float(msg.get("dt", 0.1))
        repeat = round(self.dt / PHYSICS_STEP)
        if repeat < 1 or abs(repeat * PHYSICS_STEP - self.dt) > 1e-9:
            raise ValueError(f"dt {self.dt} s is not a whole number of MetaDrive's {PHYSICS_STEP} s physics steps")
        self.wheelbase = float(msg.get("wheelbase", 2.7))
        lanes, width = int(road["lanes"]), float(road.get("lane_width", 3.5))
        length = float(road["length_m"])
        if not 1 <= lanes <= 3:
            raise ValueError(f"{lanes} lanes: MetaDrive's procedural maps have 1 to 3")
        if length <= FIRST_BLOCK_M + 10.0:
            raise ValueError(f"a {length} m road is shorter than MetaDrive's first block and a straight")
        key = (lanes, width, length, repeat)
        if self.env is None or self.road != key:
            if self.env is not None:
                self.env.close()
            self.env = self.MetaDriveEnv(self._config(lanes, width, length, repeat))
            self.road = key
        env = self.env
        env.reset(force_seed=0)
        ego = env.vehicle
        e = msg["ego"]
        self._place(ego, float(e["x"]), float(e["y"]), float(e["heading"]), float(e["speed"]))
        self._traffic(int(msg["seed"]), msg.get("task", {}), float(road["speed_limit_mps"]), lanes, width, float(e["x"]), length)
        self.last_speeds = {}
        return self.state()

    def step(self, msg):
        env = self.env
        if env is None:
            raise ValueError("step before reset")
        if "accel" not in msg or "steer" not in msg:
            raise ValueError("a step of the continuous executor needs `accel` and `steer`")
        t0 = time.perf_counter()
        action = self._action(float(msg["accel"]), float(msg["steer"]))
        _, reward, done, info = env.step(action)
        step_s = time.perf_counter() - t0
        out = self.state()
        out["reward"] = float(reward)
        out["reward_terms"] = {
            "cost": float(info.get("cost", 0.0)),
            "crash_vehicle": float(bool(info.get("crash_vehicle", False))),
            "out_of_road": float(bool(info.get("out_of_road", False))),
        }
        out["terminated"] = bool(info.get("arrive_dest", False))
        out["step_s"] = step_s
        return out

    # ---- helpers --------------------------------------------------------------------

    def _config(self, lanes, width, length, repeat):
        rest = length - FIRST_BLOCK_M
        n = math.ceil(rest / STRAIGHT_MAX_M)
        blocks = [{"id": "I", "pre_block_socket_index": 0}] + [
            {"id": "S", "pre_block_socket_index": 0, "length": rest / n} for _ in range(n)
        ]
        return {
            "use_render": False,
            "environment_num": 1,
            "start_seed": 0,
            "map_config": {
                "type": "pg_map_file",
                "config": blocks,
                "lane_num": lanes,
                "lane_width": width,
                "exit_length": FIRST_BLOCK_M,
            },
            # The traffic is the adapter's (below), not the manager's density.
            "traffic_density": 0.0,
            "traffic_mode": "trigger",
            "physics_world_step_size": PHYSICS_STEP,
            "decision_repeat": repeat,
            # OGR's step limit and outcome checks end the episode, not MetaDrive's.
            "horizon": None,
            "crash_vehicle_done": False,
        }

    def _place(self, v, x, y, heading, speed):
        """Puts `v` at OGR's (x, y, heading) moving at `speed` (MetaDrive's frame: y and
        heading flipped)."""
        np = self.np
        v.set_position([x, -y], v.HEIGHT / 2)
        v.set_heading_theta(-heading)
        v.set_velocity([math.cos(-heading), math.sin(-heading)], speed)
        v.last_position = np.array([x, -y])

    def _traffic(self, seed, task, limit, lanes, width, ego_x, length):
        """`vehicles_count` IDM vehicles ahead of the ego, the lanes in a random order
        each round, gaps of 0.75–1.25 × `gap_m` along a lane, desired speeds uniform in
        `target_speed` × the limit (those that would start within 20 m of the road's end
        are left out)."""
        count = int(task.get("vehicles_count", 0))
        if count <= 0:
            return
        np = self.np
        rng = np.random.default_rng(seed % (2**32))
        lo, hi = task.get("target_speed", [0.7, 0.8])
        gap = float(task.get("gap_m", 25.0))
        tm = self.env.engine.traffic_manager
        net = self.env.current_map.road_network
        ahead = [ego_x + CLEAR_AHEAD_M] * lanes
        order = [int(i) for _ in range(-(-count // lanes)) for i in rng.permutation(lanes)]
        for i in order[:count]:
            x = ahead[i] + rng.uniform(0.5, 1.5) * gap * 0.5
            ahead[i] = x + gap * 0.5
            if x > length - 20.0:
                continue
            at = np.array([x, i * width])  # lane i's centre, MetaDrive's frame
            index, _ = net.get_closest_lane_index(at)
            lane = net.get_lane(index)
            long, _ = lane.local_coordinates(at)
            kind = tm.random_vehicle_type()
            config = {"spawn_lane_index": lane.index, "spawn_longitude": float(long), "enable_reverse": False}
            config.update(self.env.engine.global_config["traffic_vehicle_config"])
            v = tm.spawn_object(kind, vehicle_config=config)
            policy = tm.add_policy(v.id, self.IDMPolicy, v, tm.generate_seed())
            desired = limit * float(rng.uniform(lo, hi))
            policy.NORMAL_SPEED = desired * 3.6  # MetaDrive's IDM speaks km/h
            policy.target_speed = policy.NORMAL_SPEED
            start = min(desired, limit * float(rng.uniform(0.7, 0.8)))
            v.set_velocity([1.0, 0.0], start)
            tm._traffic_vehicles.append(v)

    def _action(self, accel, steer):
        """OGR's (acceleration m/s², steering rad) as MetaDrive's [steering, throttle]."""
        ego = self.env.vehicle
        if ego.speed + accel * self.dt < 0.0:  # OGR's ego does not reverse
            accel = -ego.speed / self.dt
        if accel >= 0.0:
            # Any engine force lifts MetaDrive's idle brake; 1e-9 holds the speed.
            throttle = max(accel / (4.0 * ego.config["max_engine_force"] / ego.MASS), 1e-9)
        else:
            throttle = accel / (DECEL_PER_BRAKE * ego.config["max_brake_force"])
        wheelbase = ego.FRONT_WHEELBASE + ego.REAR_WHEELBASE
        delta = math.atan(math.tan(steer) * wheelbase / self.wheelbase)
        steering = math.degrees(delta) / ego.max_steering
        return [max(-1.0, min(1.0, steering)), max(-1.0, min(1.0, throttle))]

    def _vehicle(self, v):
        """`v` in OGR's frame, its acceleration over the last step from its speeds."""
        last = self.last_speeds.get(v.id)
        accel = 0.0 if last is None else (v.speed - last) / self.dt
        self.last_speeds[v.id] = v.speed
        x, y = v.position
        return {
            "x": float(x),
            "y": -float(y),
            "heading": -float(v.heading_theta),
            "speed": float(v.speed),
            "accel": float(accel),
        }

    def state(self):
        env = self.env
        ego = env.vehicle
        others = [self._vehicle(v) for v in env.engine.traffic_manager._traffic_vehicles if v is not ego]
        wheelbase = ego.FRONT_WHEELBASE + ego.REAR_WHEELBASE
        wheel = math.radians(ego.steering * ego.max_steering)
        return {
            "ego": self._vehicle(ego),
            # MetaDrive's front-wheel angle as OGR's bicycle steering (the same yaw rate).
            "ego_steering": math.atan(math.tan(wheel) * self.wheelbase / wheelbase),
            "others": others,
            "collision": bool(ego.crash_vehicle or ego.crash_object),
            "off_road": bool(env._is_out_of_road(ego)),
        }


def _version():
    try:
        from importlib.metadata import version

        return version("metadrive-simulator")
    except Exception:
        return "unknown"
