"""The highway-env adapter of OGR-rs's simulator bridge (protocol: docs/SIMULATORS.md).

Run by `ogr` as a child process: one JSON object per line on stdin (a request), one per
line on stdout (its reply); anything else it prints goes to stderr. It builds
highway-env's highway on the road OGR describes (lanes 3.5 m wide, OGR's length and
speed limit), places the ego where OGR's scenario puts it, lets highway-env place and
drive its own traffic (IDM / MOBIL, vehicles_count and vehicles_density from the task),
and applies OGR's executor command: its MPC's (acceleration, steering) through
highway-env's ContinuousAction, one simulation frame per step, or one of highway-env's
DiscreteMetaAction actions.

Frames: OGR's is x along the road, y to its left, headings counter-clockwise; highway-
env's y points right (its lane 0 is the leftmost, as OGR's), so y and headings change
sign here. Steering is converted so the yaw rate matches OGR's bicycle (wheelbase from
the reset request) on highway-env's (slip angle, length 5 m).

`ogr` runs this file with `bridge/serve.py` appended (the request loop every adapter
shares).
"""

import math
import time

PROTOCOL = 1
SIMULATOR = "highway-env"


def _imports():
    # Imported lazily so that a missing package is a clear error reply, not a crash.
    import numpy as np
    import highway_env
    from highway_env.envs.highway_env import HighwayEnv
    from highway_env.road.lane import LineType, StraightLane
    from highway_env.road.road import Road, RoadNetwork
    from highway_env import utils

    return np, highway_env, HighwayEnv, LineType, StraightLane, Road, RoadNetwork, utils


class Adapter:
    """One highway-env instance, reset and stepped by OGR's requests."""

    def __init__(self):
        (
            self.np,
            self.hwe,
            self.HighwayEnv,
            self.LineType,
            self.StraightLane,
            self.Road,
            self.RoadNetwork,
            self.utils,
        ) = _imports()
        self.env = None
        self.executor = None
        self.request = None
        self.wheelbase = 2.7
        self.dt = 0.1

    # ---- requests -------------------------------------------------------------------

    def hello(self, msg):
        return {
            "simulator": SIMULATOR,
            "version": getattr(self.hwe, "__version__", "unknown"),
            "protocol": PROTOCOL,
            "executors": ["continuous", "meta"],
            "maps": ["straight"],
            "reports": ["collision", "off_road", "reward", "reward_terms"],
            "signals": [
                {"name": "reward", "unit": "", "description": "highway-env's own reward of the step (HighwayEnv._reward)."},
                {"name": "collision_reward", "unit": "", "description": "1 when the ego crashed (highway-env's term)."},
                {"name": "right_lane_reward", "unit": "", "description": "The ego's lane over the rightmost lane's index."},
                {"name": "high_speed_reward", "unit": "", "description": "Forward speed mapped onto [0, 1] by reward_speed_range."},
                {"name": "on_road_reward", "unit": "", "description": "1 while the ego is on a lane."},
            ],
        }

    def reset(self, msg):
        req = msg
        road = req["map"]
        if road.get("kind") != "straight":
            raise ValueError(f"map kind `{road.get('kind')}` is not one this adapter builds (straight)")
        self.executor = req.get("executor", "continuous")
        if self.executor not in ("continuous", "meta"):
            raise ValueError(f"executor `{self.executor}` is not continuous or meta")
        self.dt = float(req.get("dt", 0.1))
        self.wheelbase = float(req.get("wheelbase", 2.7))
        freq = round(1.0 / self.dt)
        if abs(freq * self.dt - 1.0) > 1e-9:
            raise ValueError(f"dt {self.dt} s is not 1/n s (highway-env counts frames per second)")
        limit = float(road["speed_limit_mps"])
        task = req.get("task", {})
        config = {
            "simulation_frequency": freq,
            "policy_frequency": freq,
            "lanes_count": int(road["lanes"]),
            "vehicles_count": int(task.get("vehicles_count", 0)),
            "vehicles_density": float(task.get("vehicles_density", 1.0)),
            "duration": 1.0e9,  # OGR's step limit ends the episode
            "reward_speed_range": [0.5 * limit, limit],
            "offroad_terminal": True,
        }
        if self.executor == "continuous":
            config["action"] = {
                "type": "ContinuousAction",
                "acceleration_range": [-6.0, 6.0],
                "steering_range": [-math.pi / 3, math.pi / 3],
                "clip": True,
            }
        else:
            config["action"] = {
                "type": "DiscreteMetaAction",
                "target_speeds": [f * limit for f in (0.0, 0.25, 0.5, 0.75, 1.0)],
            }
        self.request = req
        if self.env is None:
            self.env = _bridged_env_class(self)(config=config)
        else:
            self.env.configure(config)
        self.env.reset(seed=int(req["seed"]) % (2**32))
        return self.state(reward=None)

    def step(self, msg):
        env = self.env
        if env is None:
            raise ValueError("step before reset")
        t0 = time.perf_counter()
        if self.executor == "continuous":
            if "accel" not in msg or "steer" not in msg:
                raise ValueError("a step of the continuous executor needs `accel` and `steer`")
            action = self._continuous(float(msg["accel"]), float(msg["steer"]))
        else:
            names = {v: k for k, v in env.action_type.actions.items()}
            meta = msg.get("meta")
            if meta not in names:
                raise ValueError(f"meta action `{meta}` is not one of {sorted(names)}")
            action = names[meta]
        env.time += 1.0 / env.config["policy_frequency"]
        env._simulate(action)
        reward = float(env._reward(action))
        terms = {k: float(v) for k, v in env._rewards(action).items()}
        step_s = time.perf_counter() - t0
        out = self.state(reward=reward)
        out["reward_terms"] = terms
        out["terminated"] = bool(env._is_terminated())
        out["step_s"] = step_s
        return out

    # ---- helpers --------------------------------------------------------------------

    def _continuous(self, accel, steer):
        """OGR's (acceleration, steering) as highway-env's normalised ContinuousAction."""
        np = self.np
        ego = self.env.vehicle
        # OGR's ego does not reverse: braking stops at standstill.
        if ego.speed + accel * self.dt < 0.0:
            accel = -ego.speed / self.dt
        # The same yaw rate: v tan(δ) / L (OGR) = v sin(β) / (l/2), β = atan(tan(δ_h) / 2).
        half = ego.LENGTH / 2.0
        s = max(-1.0, min(1.0, half * math.tan(steer) / self.wheelbase))
        delta_h = math.atan(2.0 * math.tan(math.asin(s)))
        at = self.env.action_type
        a_lo, a_hi = at.acceleration_range
        d_lo, d_hi = at.steering_range
        a_n = self.utils.lmap(accel, [a_lo, a_hi], [-1.0, 1.0])
        d_n = self.utils.lmap(-delta_h, [d_lo, d_hi], [-1.0, 1.0])  # y flips
        return np.array([a_n, d_n], dtype=float)

    @staticmethod
    def _vehicle(v):
        a = v.action.get("acceleration", 0.0) if isinstance(v.action, dict) else 0.0
        return {
            "x": float(v.position[0]),
            "y": -float(v.position[1]),
            "heading": -float(v.heading),
            "speed": float(v.speed),
            "accel": float(a),
        }

    def state(self, reward):
        env = self.env
        ego = env.vehicle
        steer = ego.action.get("steering", 0.0) if isinstance(ego.action, dict) else 0.0
        out = {
            "ego": self._vehicle(ego),
            "ego_steering": -float(steer),
            "others": [self._vehicle(v) for v in env.road.vehicles if v is not ego],
            "collision": bool(ego.crashed),
            "off_road": not bool(ego.on_road),
        }
        if reward is not None:
            out["reward"] = reward
        return out


def _bridged_env_class(adapter):
    """HighwayEnv on OGR's road, with OGR's ego placement (a class per adapter)."""
    np = adapter.np
    StraightLane, LineType = adapter.StraightLane, adapter.LineType
    Road, RoadNetwork, utils = adapter.Road, adapter.RoadNetwork, adapter.utils

    class BridgedHighwayEnv(adapter.HighwayEnv):
        def _create_road(self):
            road = adapter.request["map"]
            width = float(road.get("lane_width", 3.5))
            length = float(road["length_m"])
            lanes = int(road["lanes"])
            net = RoadNetwork()
            for i in range(lanes):
                lines = [
                    LineType.CONTINUOUS_LINE if i == 0 else LineType.STRIPED,
                    LineType.CONTINUOUS_LINE if i == lanes - 1 else LineType.NONE,
                ]
                net.add_lane(
                    "0",
                    "1",
                    StraightLane(
                        np.array([0.0, i * width]),
                        np.array([length, i * width]),
                        width=width,
                        line_types=lines,
                        speed_limit=float(road["speed_limit_mps"]),
                    ),
                )
            self.road = Road(
                network=net,
                np_random=self.np_random,
                record_history=False,
            )

        def _create_vehicles(self):
            req = adapter.request
            e = req["ego"]
            ego = self.action_type.vehicle_class(
                self.road,
                np.array([float(e["x"]), -float(e["y"])]),
                -float(e["heading"]),
                float(e["speed"]),
            )
            self.controlled_vehicles = [ego]
            self.road.vehicles.append(ego)
            task = req.get("task", {})
            other = utils.class_from_path(self.config["other_vehicles_type"])
            lo, hi = task.get("target_speed", [0.7, 0.8])
            limit = float(req["map"]["speed_limit_mps"])
            idm = task.get("idm", {})
            for _ in range(int(task.get("vehicles_count", 0))):
                v = other.create_random(self.road, spacing=1 / self.config["vehicles_density"])
                v.randomize_behavior()
                v.target_speed = limit * self.np_random.uniform(lo, hi)
                v.speed = min(v.speed, v.target_speed)
                for key in ("TIME_WANTED", "DISTANCE_WANTED", "COMFORT_ACC_MAX", "POLITENESS"):
                    if key in idm:
                        setattr(v, key, float(idm[key]))
                self.road.vehicles.append(v)

        def _is_truncated(self):
            return False

    return BridgedHighwayEnv
