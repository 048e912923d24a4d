"""WMO: WM whose base station also re-solves the order of the waypoints left (beyond the paper).

WM keeps the coverage plan's order, so a barrel that closes an aisle costs a long way
round to the waypoint just past it (back out, along a neighbouring aisle, in from the far
end) and then the aisles after it are flown as planned. The Table 5 oracle shows what the
order is worth: with every barrel known, visiting the waypoints in the order that suits
reaches all of them in 360 s (Env 3 at 10 %), the plan's order flown as ``known`` 95 %. WMO does what a base
station can do without that knowledge: whenever WM would call it (stuck beyond local
recovery), it orders every waypoint not yet reached as an open tour from the drone
(``planning.tour.solve_tour``, greedy descent so that an episode is the same for a seed
whatever the machine's load) over shortest paths on what is known then
(``planning.orienteering.grid_distances``: rows, posts and measured obstacles grown by a
cell; unseen space open). It takes that order only when it is at least
``reorder_gain_m`` (20 m) shorter on that map than the order it flies (unseen space may
be closed, and a reorder through it was what lost time in the trials), plans the new
coverage path through the waypoints in that order, and the drone flies the first leg as
WM flies a base-station route; otherwise it replans as WM does.

It also turns on WM's two time-saving options (``ORDERING_DEFAULTS``): the base station
is asked after 0.5 s without a local route, and plans on distance-first costs.
``smooth`` string-pulls its routes as WM's (the legs of a reordered path each on its own;
off, as in WM). And when
its order is done with waypoints passed by (a leg reached one past them), it goes back
for those as an order of their own (``sweeps`` times at most) instead of hovering out the
battery. On Env 3 at 10 %, seeds 0-9, the two options took WMO from 73 % to 78 %. Over
20 layouts (docs/results/table5_env3_10pct_20seeds.md) WMO reaches 73 % of the waypoints
against WM's 67 %, more than WM on 13 layouts (by 1-25), fewer on 2 (by 6 and 19).

Scoring: a waypoint counts whenever the drone comes within the reach radius
(``targets_waypoints = False``), because the order is the planner's own; the plan's
order means nothing to it. Everything else is WM's.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from vinescout.geometry import arc_lengths, lookahead_yaw
from vinescout.planning.astar import astar
from vinescout.planning.orienteering import grid_distances
from vinescout.planning.tour import solve_tour
from vinescout.sim.planners.base import (KEEP, MissionInfo, Observation, PlanResult, PlanStatus, check_options,
                                         register_planner)
from vinescout.sim.planners.memory import BASE_STATION_COSTS, MemoryPlanner
from vinescout.sim.types import WAYPOINTS_AHEAD

ORDERING_DEFAULTS = {"hold_to_base_s": 0.5, "base_scheme": BASE_STATION_COSTS}
"""WM's options WMO sets (see ``sim.planners.memory``); a keyword given to WMO wins."""
UNREACHABLE_M = 1e6
"""Stand-in length (m) for a pair no known path joins, so that the tour is still solved.
The path through the order then has no leg to such a waypoint either, and the reorder
falls back to WM's own replan (``_path_through`` returns None): a waypoint walled in by
measured obstacles blocks every reorder until it is skipped. In Env 3 at 10 %, seeds 0-4,
that never happened (every reorder not taken was refused by ``reorder_gain_m``)."""


def _length(d: np.ndarray, seq) -> float:
    """Length of the open route from node 0 through ``seq`` (indices of nodes 1..)."""
    nodes = [0, *(int(k) + 1 for k in seq)]
    return float(sum(d[a, b] for a, b in zip(nodes, nodes[1:])))


@register_planner("WMO")
class OrderingMemoryPlanner(MemoryPlanner):
    name = "WMO"
    targets_waypoints = False

    def __init__(self, *, reorder_gain_m: float = 20.0, order_time_limit_s: float = 10.0, sweeps: int = 2,
                 **kwargs) -> None:
        check_options(self.name, positive={"order_time_limit_s": order_time_limit_s},
                      non_negative={"reorder_gain_m": reorder_gain_m}, counts={"sweeps": sweeps})
        super().__init__(**{**ORDERING_DEFAULTS, **kwargs})
        self.sweeps = sweeps
        self.reorder_gain_m = reorder_gain_m
        self.order_time_limit_s = order_time_limit_s

    def reset(self, mission: MissionInfo, rng: np.random.Generator) -> PlanResult:
        self.plan_mission = mission
        self.order = np.arange(len(mission.waypoints))  # position in the flown order -> plan index
        self.cursor = 0  # position of the waypoint aimed at
        self.reorders = 0
        self.sweeps_done = 0
        return super().reset(mission, rng)

    # -- the flown order -------------------------------------------------------------------

    def _in_order(self, obs: Observation) -> Observation:
        """``obs`` in the flown order: its reached mask and the next waypoint. The target
        moves on past the waypoints reached, and past one missed when one of the
        ``WAYPOINTS_AHEAD`` after it is reached (as the episode's in-order rule does), but
        not past all of them because a leg happened to cross a waypoint far ahead in the
        order: every waypoint counts whenever it is reached, so that says nothing of the
        ones before it."""
        reached = np.asarray(obs.reached, dtype=bool)[self.order]
        k = self.cursor
        while True:
            window = np.flatnonzero(reached[k:k + WAYPOINTS_AHEAD + 1])
            if not len(window):
                break
            k += int(window.max()) + 1
        self.cursor = min(k, len(reached))
        return dataclasses.replace(obs, reached=reached, next_waypoint=self.cursor)

    def update(self, obs: Observation) -> PlanResult:
        obs = self._in_order(obs)
        if obs.next_waypoint >= len(self.order):
            # every waypoint of the order passed: go back for the ones passed by, as an
            # order of their own, up to ``sweeps`` times; then hover (the episode ends on
            # its own rules)
            if self.sweeps_done < self.sweeps and not obs.reached.all():
                self.sweeps_done += 1
                res = self._reorder(obs, sweep=True)
                if res is not None:
                    return res
            return KEEP
        return super().update(obs)

    def _skip(self, obs: Observation, lm, episode_next: int) -> PlanResult:
        """As WM, without the plan's window: every waypoint counts whenever it is reached."""
        k = obs.next_waypoint
        if k + 1 >= len(self.order):
            return PlanResult(PlanStatus.GIVE_UP, kind="stuck", info={"next_waypoint": int(self.order[k])})
        self.cursor = max(self.cursor, k + 1)
        return super()._skip(obs, lm, k)

    # -- the base station ------------------------------------------------------------------

    def _global_replan(self, obs: Observation, lm) -> PlanResult:
        res = self._reorder(obs)
        if res is not None:
            return res
        return super()._global_replan(obs, lm)

    def _reorder(self, obs: Observation, *, sweep: bool = False) -> PlanResult | None:
        """Order the waypoints left as an open tour from the drone and plan through them;
        None when nothing is left to order, or (unless ``sweep``: the order is done and
        these were passed by) the new order is not clearly shorter (WM's own replan then)."""
        reached = obs.reached  # in the flown order (``update`` made ``obs`` so)
        left = np.flatnonzero(~reached)  # positions in the flown order, missed ones included
        if len(left) < (1 if sweep else 2):
            return None
        mem = self.memory
        wps = self.plan_mission.waypoints[self.order[left], :2]
        cells = mem.grid.to_cell(np.vstack([obs.pose.xy[None], wps]))
        blocked = self._base_station_obstacles(1)
        blocked[cells[:, 0], cells[:, 1]] = False  # the drone's and the waypoints' own cells
        d = grid_distances(blocked, mem.grid.cell, cells)
        d = np.where(np.isfinite(d), d, UNREACHABLE_M)
        n = len(d)
        m = np.zeros((n + 1, n + 1))  # node n: a free end (open tour), reached from anywhere for 0
        m[:n, :n] = d
        m[n, 1:n] = UNREACHABLE_M * 10  # ... and left only back to the start
        # greedy descent: the same map always gives the same order (guided local search
        # would give what fits in its time, and the episode would depend on the load)
        tour = solve_tour(m, depot=0, time_limit_s=self.order_time_limit_s, metaheuristic="GREEDY_DESCENT")
        seq = [k - 1 for k in tour if 0 < k < n]  # indices into ``left``
        if not sweep and _length(d, seq) > _length(d, range(len(left))) - self.reorder_gain_m:
            return None  # not clearly shorter than the order flown: WM's own replan
        k0 = len(reached) - len(left)  # the reached ones keep the front of the order
        new_order = np.concatenate([self.order[np.flatnonzero(reached)], self.order[left[seq]]])
        path, index = self._path_through(obs, self.plan_mission.waypoints[new_order[k0:], :2], blocked)
        if path is None:
            return None
        self.order = new_order
        self.reorders += 1
        self.cursor = k0
        wi = np.concatenate([np.zeros(k0, dtype=np.int64), index])
        self.mission = dataclasses.replace(self.plan_mission, global_path=path,
                                           waypoints=self.plan_mission.waypoints[new_order], waypoint_index=wi)
        # WM's per-waypoint state belongs to the old order
        self.skip_to = 0
        self.tries = 0
        self.global_tries += 1
        first = path[: int(index[0]) + 1]
        self.mode = "detour"
        self.base_route = first
        self.base_along = arc_lengths(first)
        self._reset_progress(obs.t, float(self.base_along[-1]), k0)
        return PlanResult(PlanStatus.NEW, first, kind="global_replan",
                          info={"reordered": int(len(seq)), "next": int(new_order[k0]), "reorders": self.reorders})

    def _path_through(self, obs: Observation, xy: np.ndarray, blocked: np.ndarray):
        """Dense path from the drone through ``xy`` in order (A* legs on W costs of what is
        known), and each waypoint's index in it; None if a leg has no route."""
        mem = self.memory
        cells = mem.grid.to_cell(np.vstack([obs.pose.xy[None], xy]))
        costs = self._global_costs(blocked, tuple(tuple(int(v) for v in c) for c in cells))
        pts = [obs.pose.xy[None]]
        index = []
        count = 1
        for a, b in zip(cells[:-1], cells[1:]):
            r = astar(costs, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])))
            if r.path is None:
                return None, None
            leg = mem.grid.to_metric(r.path[1:]) if len(r.path) > 1 else np.zeros((0, 2))
            if len(leg):
                leg[-1] = xy[len(index)]
                leg = self._smoothed(np.vstack([pts[-1][-1:], leg]), costs, blocked)[1:]
            else:
                leg = xy[len(index)][None]
            pts.append(leg)
            count += len(leg)
            index.append(count - 1)
        dense = np.concatenate(pts)
        route = np.column_stack([dense, np.full(len(dense), self.mission.altitude),
                                 lookahead_yaw(dense, 5, obs.pose.yaw)])
        return route, np.asarray(index, dtype=np.int64)
