"""Synthetic highway on/off-ramp traffic: the paper's drone-recorded ramp scenes, simulated.

The future of a vehicle here is genuinely multimodal: it may keep its lane, change lanes, take the
off-ramp (diverge) or merge in from the on-ramp. Only numpy; deterministic per seed.

Road (metres; x along the direction of travel, y to the left, so the ramps lie towards -y)
    Mainline lanes 0 (left), 1, 2 (right), 3.5 m wide, centred at y = -1.75, -5.25, -8.75. Lane 3
    is the ramp lane: beside lane 2 (y = -12.25) it is a straight acceleration lane
    (``merge_start .. merge_end``) or deceleration lane (``diverge_start .. diverge_end``); the
    on-ramp joins the first and the off-ramp leaves the second along one arc, its heading eased
    from 0 to 0.5 rad (29 deg) over 120 m, then straight. Positions along every lane are arc
    lengths ``s``; on the mainline x = s.

    ``diverge``  road 0-500 m; deceleration lane 180-330 m, then the off-ramp.
    ``merge``    road 0-500 m; the on-ramp joins at 170 m, its acceleration lane ends at 320 m.
    ``mixed``    road 0-550 m; an on-ramp upstream (acceleration lane 120-250 m) and an off-ramp
                 downstream (deceleration lane 320-420 m). On-ramp vehicles always merge; exits
                 are drawn for mainline vehicles only.
    ``weave``    road 0-500 m; the on-ramp joins at 150 m and lane 3 runs on as one auxiliary
                 lane to the off-ramp's gore at 300 m: mergers leave it and exiters enter it along
                 the same 150 m, so the two flows cross (a weaving section, which none of the
                 others has). On-ramp vehicles always merge, as in ``mixed``.

    The camera sees x >= 0 and y >= -45 m: vehicles enter 150 m upstream of it (so entering is
    never seen) and leave at the end of the road or of the ramp's view. 60 s of warm-up run
    before t = 0, so the road is already busy when recording starts.

Traffic (per-driver values drawn uniformly in the ranges given)
    Poisson arrivals: 1400 / 1500 / 1200 veh/h on lanes 0 / 1 / 2 and 650 veh/h on the on-ramp
    (500 veh/h in ``mixed`` and ``weave``, where lane 2 also carries the exiters). An arrival
    waits until it can enter at no less than the speed of the vehicle ahead with IDM braking at
    most 0.5 m/s^2 (closer entries would start braking waves). Mean speeds come out at ~15 m/s
    in ``diverge``, ~14 m/s in ``weave`` and 11-12 m/s with stop-and-go near the on-ramp in the
    others; about 700-800 vehicles pass in 600 s, as the three lanes are near capacity and more
    demand would only queue off-camera.

    Cars: length 4.2-5.0 m, desired speed N(19.5, 1.5) m/s (the limit, 70 km/h, is 19.4 m/s),
    acceleration 1.2-2.0 m/s^2, comfortable deceleration 1.8-2.5 m/s^2, time headway 0.9-1.4 s,
    standstill gap 1.5-2.5 m, lane-change duration 3-4 s. Trucks (1 / 6 / 16 % of lanes 0 / 1 / 2,
    6 % of the on-ramp): 10-14 m, N(16, 1) m/s, 0.6-0.9 m/s^2, 1.5 m/s^2, 1.4-2.0 s, 4-5 s.
    On the on-ramp and, for exiters, in the deceleration lane and on the off-ramp, desired speed
    is a ramp speed of 11.5-14 m/s (~45 km/h).

    Longitudinal: IDM (exponent 4), acceleration clipped to [-9, a] m/s^2; above the desired
    speed the free-road term brakes no harder than comfortable, so exiters slow down smoothly.
    A vehicle changing lanes follows the stricter of its leaders in both lanes and is a leader in
    both. Mergers brake kinematically for the end of the acceleration lane once stopping there
    needs more than their comfortable deceleration. Gap seeking: a merger falls in behind the
    lane-2 vehicle ahead of it, an exiter near the gore behind the vehicle ahead in the lane it
    needs (both braking at most comfortably), and lane-2 drivers with politeness > 0.2 brake up
    to 1 m/s^2 to let a merger ahead of them in.

    Lateral: MOBIL with politeness 0-0.5, threshold 0.4-1.0 m/s^2 and a 0.1 m/s^2 keep-right
    bias; the new follower may be made to brake at most 4 m/s^2 (up to 6 m/s^2 as a merger or
    exiter runs out of road) and at least 1 m of bumper gap must remain front and back. The
    lateral motion follows a minimum-jerk profile over the driver's lane-change duration; 3 s
    (exiters 1 s) pass before the next one. Two changes onto one lane within 40 m in one step
    are never both accepted.

    Routes: 5 / 30 / 35 % of the vehicles entering on lanes 0 / 1 / 2 intend to take the
    off-ramp. Within 150 m of the gore per lane change still needed they get a right bias of
    0.6 m/s^2 growing to 3.6 m/s^2, and they never move left; an exiter that can no longer
    reach lane 3 by 30 m past the gore drives on. Mergers get a left bias of 1 m/s^2 growing to
    4 m/s^2 along the acceleration lane, and lane-2 drivers a 0.3 m/s^2 courtesy bias to move
    left from 100 m before the on-ramp joins until its lane ends. Changes to or from lane 3
    must end beside the mainline (onto the off-ramp: by 30 m past the gore).

Output
    Recorded at ``sample_hz`` (default 10 Hz) for t in [0, duration_s); the internal step is
    0.1 s (or one sample period if that is finer). Positions are vehicle centres with N(0, 5 cm)
    detection noise per coordinate. Agent ids number vehicles in order of first appearance.

Tracker degradation (`degrade`, off unless asked for)
    What a real tracker adds to these clean tracks, for data sets that should look measured:
    extra N(0, ``noise_m``^2) position noise per coordinate, single frames lost at random
    (``drop_rate`` of the rows) and gaps (``gap_per_s`` per second of each track, each losing
    every frame of the agent for ``gap_s`` seconds, drawn uniformly). Lost frames are rows
    missing from the table, so a reader meets them as a real recording's: a lost frame or two is
    interpolated over, a gap longer than a model step splits the track. Deterministic per seed.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gcf_rt.atomic import AtomicFile
from gcf_rt.errors import GcfError
from gcf_rt.tracks import TrackTable, table_from_arrays

SCENARIOS = ("diverge", "merge", "mixed", "weave")

LANE_WIDTH = 3.5
RAMP = 3  # index of the ramp lane, right of mainline lanes 0..2
ENTRY_M = 150.0  # vehicles enter this far upstream of the view, so entering is never seen
VIEW_DEPTH_M = 45.0  # the view covers x >= 0 and y >= -VIEW_DEPTH_M
WARMUP_S = 60.0
SIM_HZ = 10.0
NOISE_M = 0.05

# Ramp arc: heading eased from 0 to TURN_RAD over TURN_M metres, then straight.
TURN_RAD = 0.5
TURN_M = 120.0
_ARC_STEP = 0.5
_ARC_LENGTH = 400.0

# Mainline arrivals (veh/h) on lanes 0, 1, 2; shares by source: lanes 0, 1, 2, on-ramp.
MAINLINE_VEH_H = (1400.0, 1500.0, 1200.0)
TRUCK_SHARE = (0.01, 0.06, 0.16, 0.06)
EXIT_SHARE = (0.05, 0.30, 0.35, 0.0)

ENTRY_BRAKE = 0.5     # m/s^2, the most an entering vehicle may have to brake
MAX_BRAKE = 9.0       # m/s^2, physical limit of any manoeuvre
SAFE_BRAKE = 4.0      # m/s^2 a lane change may impose on the new follower
URGENT_BRAKE = 6.0    # ... when a merger or exiter is running out of road
MIN_GAP = 1.0         # m, bumper gap needed front and back to change lanes (< any gap0)
KEEP_RIGHT = 0.1      # lane-change biases in m/s^2 (see the module docstring)
EXIT_BIAS = 0.6
MERGE_BIAS = 1.0
URGENCY_BIAS = 3.0
COURTESY_BIAS = 0.3
COURTESY_AHEAD_M = 100.0  # courtesy starts this far upstream of the acceleration lane
EXIT_PLAN_M = 150.0   # exit urgency builds over this distance per lane change still needed
YIELD_POLITENESS = 0.2  # drivers at least this polite yield to mergers
YIELD_BRAKE = 1.0     # m/s^2, the most a yielding driver brakes for a merger
COOLDOWN_S = 3.0
EXIT_COOLDOWN_S = 1.0  # ... for a driver heading for the exit
GORE_SLACK_M = 30.0   # a change onto the off-ramp may end this far past the gore
CONFLICT_M = 40.0     # of changes sharing a lane this close in one step only one starts

_KEY = 10_000.0  # lane stride of the (lane, s) sort key; far wider than the range of s


@dataclass(frozen=True)
class Layout:
    """Where lane 3 (the ramp lane) runs beside the mainline, in metres along it.

    The on-ramp joins the acceleration lane ``merge_start .. merge_end``; the deceleration lane
    ``diverge_start .. diverge_end`` leads onto the off-ramp. A layout without one gives it zero
    length at the road's start or end, where no vehicle can use it. ``ramp_veh_h`` is the
    on-ramp's demand.
    """

    merge_start: float
    merge_end: float
    diverge_start: float
    diverge_end: float
    road_end: float
    ramp_veh_h: float

    @property
    def on_ramp(self) -> bool:
        return self.merge_end > 0.0

    @property
    def off_ramp(self) -> bool:
        return self.diverge_start < self.road_end


LAYOUTS = {
    "diverge": Layout(merge_start=0.0, merge_end=0.0, diverge_start=180.0, diverge_end=330.0,
                      road_end=500.0, ramp_veh_h=0.0),
    "merge": Layout(merge_start=170.0, merge_end=320.0, diverge_start=500.0, diverge_end=500.0,
                    road_end=500.0, ramp_veh_h=650.0),
    # Lane 2 also carries the exiters here, so it has fewer gaps for mergers.
    "mixed": Layout(merge_start=120.0, merge_end=250.0, diverge_start=320.0, diverge_end=420.0,
                    road_end=550.0, ramp_veh_h=500.0),
    # One lane 3 serves both ramps: the acceleration lane is the deceleration lane.
    "weave": Layout(merge_start=150.0, merge_end=300.0, diverge_start=150.0, diverge_end=300.0,
                    road_end=500.0, ramp_veh_h=500.0),
}


@dataclass(frozen=True)
class Fleet:
    """Per-vehicle constants in arrival order (SI units; ``source`` is the entry lane)."""

    source: np.ndarray
    arrival: np.ndarray
    length: np.ndarray
    v0: np.ndarray
    v_ramp: np.ndarray
    accel: np.ndarray
    decel: np.ndarray
    headway: np.ndarray
    gap0: np.ndarray
    polite: np.ndarray
    threshold: np.ndarray
    lc_time: np.ndarray
    exits: np.ndarray


@dataclass
class Cars:
    """The vehicles on the road now; every array is indexed alike (position in ``idx``)."""

    idx: np.ndarray       # vehicle number (Fleet row)
    s: np.ndarray         # centre, arc length along the lane (m)
    v: np.ndarray         # speed along the lane (m/s)
    lane: np.ndarray      # current lane, or target lane while changing
    from_lane: np.ndarray
    lc_clock: np.ndarray  # seconds into the lane change, negative when not changing
    cooldown: np.ndarray  # seconds until the next lane change may start
    exits: np.ndarray     # still heading for the off-ramp

    @classmethod
    def empty(cls) -> Cars:
        f, i = np.zeros(0), np.zeros(0, dtype=np.int64)
        return cls(i, f, f, i, i, f, f, np.zeros(0, dtype=bool))

    def take(self, keep: np.ndarray) -> Cars:
        return Cars(*(getattr(self, name)[keep] for name in self.__dataclass_fields__))

    def append(self, other: Cars) -> Cars:
        return Cars(*(np.concatenate([getattr(self, n), getattr(other, n)])
                      for n in self.__dataclass_fields__))

    @property
    def changing(self) -> np.ndarray:
        return self.lc_clock >= 0.0


class LaneIndex:
    """Vehicles sorted by (lane, s); a vehicle changing lanes is listed in both its lanes."""

    def __init__(self, cars: Cars) -> None:
        moving = np.flatnonzero(cars.changing)
        lane = np.concatenate([cars.lane, cars.from_lane[moving]])
        veh = np.concatenate([np.arange(len(cars.s)), moving])
        key = lane * _KEY + cars.s[veh]
        order = np.argsort(key, kind="stable")
        self.key, self.lane, self.veh = key[order], lane[order], veh[order]

    def ahead(self, lane: np.ndarray, s: np.ndarray, *, level: bool = False) -> np.ndarray:
        """The nearest vehicle in ``lane`` ahead of ``s`` (-1 if none).

        ``level`` also counts one exactly level with ``s``: for another lane, where it is in the
        way (two vehicles enter side by side), not for one's own lane, where it is oneself.
        """
        side = "left" if level else "right"
        return self._lookup(lane, np.searchsorted(self.key, lane * _KEY + s, side=side))

    def behind(self, lane: np.ndarray, s: np.ndarray) -> np.ndarray:
        """The nearest vehicle in ``lane`` strictly behind ``s`` (-1 if none)."""
        return self._lookup(lane, np.searchsorted(self.key, lane * _KEY + s, side="left") - 1)

    def _lookup(self, lane: np.ndarray, pos: np.ndarray) -> np.ndarray:
        if self.key.size == 0:
            return np.full(pos.shape, -1)
        inside = (pos >= 0) & (pos < self.key.size)
        pos = np.clip(pos, 0, self.key.size - 1)
        return np.where(inside & (self.lane[pos] == lane), self.veh[pos], -1)


def simulate(scenario: str, seed: int, duration_s: float = 600.0, *,
             sample_hz: float = 10.0) -> TrackTable:
    """Simulate ``duration_s`` seconds of one scenario and return the recorded tracks.

    Rows are (t in seconds from 0, agent id, x, y in metres), sampled at ``sample_hz``.
    """
    if scenario not in LAYOUTS:
        raise GcfError(f"unknown scenario {scenario!r}; expected one of {SCENARIOS}")
    if not (duration_s > 0 and sample_hz > 0):
        raise GcfError("duration_s and sample_hz must be positive")
    layout = LAYOUTS[scenario]
    rng = np.random.default_rng(seed)
    substeps = max(1, round(SIM_HZ / sample_hz))
    dt = 1.0 / (sample_hz * substeps)
    warm_samples = round(WARMUP_S * sample_hz)
    n_samples = int(np.ceil(duration_s * sample_hz - 1e-9))
    fleet = _draw_fleet(rng, layout, -warm_samples / sample_hz, duration_s)

    queues = [np.flatnonzero(fleet.source == src) for src in range(RAMP + 1)]
    heads = [0] * len(queues)
    cars = Cars.empty()
    times, ids, points = [], [], []
    for step in range((warm_samples + n_samples) * substeps):
        sample, sub = divmod(step, substeps)
        t = (sample - warm_samples) / sample_hz + sub * dt
        cars = _spawn(cars, fleet, layout, queues, heads, t)
        if sub == 0 and sample >= warm_samples and cars.s.size:
            xy = _positions(cars, fleet, layout)
            seen = (xy[:, 0] >= 0.0) & (xy[:, 1] >= -VIEW_DEPTH_M)  # the camera's view
            times.append(np.full(int(seen.sum()), (sample - warm_samples) / sample_hz))
            ids.append(cars.idx[seen])
            points.append(xy[seen])
        if cars.s.size:
            cars = _advance(cars, fleet, layout, dt)

    time = np.concatenate(times) if times else np.zeros(0)
    vehicle = np.concatenate(ids) if ids else np.zeros(0, dtype=np.int64)
    xy = np.concatenate(points) if points else np.zeros((0, 2))
    xy = xy + rng.normal(0.0, NOISE_M, xy.shape)
    return table_from_arrays(time, _by_first_appearance(vehicle), xy,
                             source=f"synth:{scenario}:{seed}")


def write_tracks_csv(table: TrackTable, path: str | Path) -> None:
    """Write a track table as CSV with header ``t,agent_id,x,y`` (t in seconds, x/y in metres)."""
    names = table.agent_names[table.agent]
    rows = (f"{t:.3f},{a},{x:.4f},{y:.4f}\n"
            for t, a, (x, y) in zip(table.time.tolist(), names.tolist(), table.xy.tolist()))
    with AtomicFile(Path(path)) as out:
        out.write("t,agent_id,x,y\n")
        out.writelines(rows)


@dataclass(frozen=True)
class Degradation:
    """How `degrade` spoils clean tracks (the module docstring); the defaults spoil nothing."""

    noise_m: float = 0.0  # sigma of the extra position noise per coordinate, metres
    drop_rate: float = 0.0  # share of the rows lost one by one
    gap_per_s: float = 0.0  # gaps per second of each track
    gap_s: tuple[float, float] = (0.5, 2.0)  # the range of a gap's length, seconds

    def __post_init__(self) -> None:
        lo, hi = self.gap_s
        if not (self.noise_m >= 0 and 0 <= self.drop_rate < 1 and self.gap_per_s >= 0
                and 0 < lo <= hi):
            raise GcfError(f"{self} is out of range")


def degrade(table: TrackTable, degradation: Degradation, seed: int) -> TrackTable:
    """``table`` as a tracker would deliver it: noisier, with single frames and short stretches
    of each track missing (rows left out, not marked)."""
    if not len(table):
        return table
    rng = np.random.default_rng(seed)
    lost = (rng.random(len(table)) < degradation.drop_rate) | _in_gaps(table, degradation, rng)
    xy = table.xy + rng.normal(0.0, degradation.noise_m, table.xy.shape)
    keep = ~lost
    return table_from_arrays(table.time[keep], table.agent_names[table.agent[keep]], xy[keep],
                             source=f"{table.source}:degraded")


def _in_gaps(table: TrackTable, degradation: Degradation, rng: np.random.Generator
             ) -> np.ndarray:
    """Rows inside a gap: per agent, Poisson(gap_per_s x its track's seconds) gaps, each from a
    uniform time of the track for a uniform ``gap_s``."""
    n_agents = len(table.agent_names)
    first, last = np.full(n_agents, np.inf), np.full(n_agents, -np.inf)
    np.minimum.at(first, table.agent, table.time)
    np.maximum.at(last, table.agent, table.time)
    span = last - first
    agent = np.repeat(np.arange(n_agents), rng.poisson(degradation.gap_per_s * span))
    start = first[agent] + rng.random(agent.size) * span[agent]
    end = start + rng.uniform(*degradation.gap_s, agent.size)
    # One sorted key for (agent, time), agents far enough apart that no gap reaches the next.
    t0, stride = table.time.min(), np.ptp(table.time) + degradation.gap_s[1] + 1.0
    order = np.lexsort((table.time, table.agent))
    key = table.agent[order] * stride + (table.time[order] - t0)
    cover = np.zeros(len(table) + 1, dtype=np.int64)
    np.add.at(cover, np.searchsorted(key, agent * stride + (start - t0)), 1)
    np.add.at(cover, np.searchsorted(key, agent * stride + (end - t0)), -1)
    inside = np.zeros(len(table), dtype=bool)
    inside[order] = np.cumsum(cover[:-1]) > 0
    return inside


def _draw_fleet(rng: np.random.Generator, layout: Layout, t0: float, t1: float) -> Fleet:
    """Poisson arrivals on every source of ``layout`` over [t0, t1), with their drivers."""
    sources, arrivals = [], []
    for src, flow in enumerate(MAINLINE_VEH_H + (layout.ramp_veh_h,)):
        count = rng.poisson(flow / 3600.0 * (t1 - t0))
        sources.append(np.full(count, src))
        arrivals.append(rng.uniform(t0, t1, count))
    source, arrival = np.concatenate(sources), np.concatenate(arrivals)
    order = np.argsort(arrival, kind="stable")
    source, arrival = source[order], arrival[order]
    n = source.size

    def pick(truck_range: tuple[float, float], car_range: tuple[float, float]) -> np.ndarray:
        return np.where(truck, rng.uniform(*truck_range, n), rng.uniform(*car_range, n))

    truck = rng.random(n) < np.asarray(TRUCK_SHARE)[source]
    v0 = np.clip(np.where(truck, rng.normal(16.0, 1.0, n), rng.normal(19.5, 1.5, n)), 13.0, 25.0)
    exits = layout.off_ramp & (rng.random(n) < np.asarray(EXIT_SHARE)[source])
    return Fleet(
        source=source,
        arrival=arrival,
        length=pick((10.0, 14.0), (4.2, 5.0)),
        v0=v0,
        v_ramp=np.minimum(rng.uniform(11.5, 14.0, n), v0),
        accel=pick((0.6, 0.9), (1.2, 2.0)),
        decel=pick((1.5, 1.5), (1.8, 2.5)),
        headway=pick((1.4, 2.0), (0.9, 1.4)),
        gap0=rng.uniform(1.5, 2.5, n),
        polite=rng.uniform(0.0, 0.5, n),
        threshold=rng.uniform(0.4, 1.0, n),
        lc_time=pick((4.0, 5.0), (3.0, 4.0)),
        exits=exits,
    )


def _spawn(cars: Cars, fleet: Fleet, layout: Layout, queues: list[np.ndarray],
           heads: list[int], t: float) -> Cars:
    """Enter at s = -ENTRY_M the first waiting arrival of each source whose entry has room.

    It enters at the highest speed between the speed of the vehicle ahead and its own desired
    speed at which IDM would brake no harder than ``ENTRY_BRAKE``, and waits while there is none:
    entering closer would start a braking wave at the edge of the view.
    """
    new = []
    for src, queue in enumerate(queues):
        if heads[src] >= queue.size or fleet.arrival[queue[heads[src]]] > t:
            continue
        i = queue[heads[src]]
        v0 = fleet.v_ramp[i] if src == RAMP else fleet.v0[i]
        speed = v0
        in_lane = np.flatnonzero((cars.lane == src) | (cars.changing & (cars.from_lane == src)))
        if in_lane.size:
            last = in_lane[np.argmin(cars.s[in_lane])]
            gap = (cars.s[last] + ENTRY_M
                   - 0.5 * (fleet.length[cars.idx[last]] + fleet.length[i]))
            trial = np.linspace(v0, min(v0, cars.v[last]), 21)
            one = np.ones_like(trial)
            acc = _idm(trial, v0 * one, fleet.accel[i] * one, fleet.decel[i] * one,
                       fleet.headway[i] * one, fleet.gap0[i] * one, gap * one,
                       trial - cars.v[last])
            fits = np.flatnonzero(acc >= -ENTRY_BRAKE)
            if gap <= fleet.gap0[i] or not fits.size:
                continue
            speed = trial[fits[0]]
        heads[src] += 1
        new.append((i, speed, src))
    if not new:
        return cars
    idx, speed, lane = (np.array(col) for col in zip(*new))
    lane, zeros = lane.astype(np.int64), np.zeros(len(new))
    return cars.append(Cars(idx.astype(np.int64), zeros - ENTRY_M, speed.astype(float), lane,
                            lane.copy(), zeros - 1.0, zeros.copy(), fleet.exits[idx]))


def _advance(cars: Cars, fleet: Fleet, layout: Layout, dt: float) -> Cars:
    """One time step: accelerations, lane-change decisions, ballistic update, exits."""
    drv = _drivers(fleet, cars.idx)
    index = LaneIndex(cars)
    v0 = np.where((cars.lane == RAMP) & (cars.exits | (cars.s < layout.merge_start)),
                  drv.v_ramp, drv.v0)
    acc = _accelerations(cars, drv, index, v0, layout)
    movers, targets = _lane_changes(cars, drv, index, acc, v0, layout)
    cars.from_lane[movers] = cars.lane[movers]
    cars.lane[movers] = targets
    cars.lc_clock[movers] = 0.0

    v_new = np.maximum(cars.v + acc * dt, 0.0)
    # A vehicle that stops within the step travels its braking distance, not the mean speed.
    stop = cars.v * cars.v / (2.0 * np.maximum(-acc, 1e-9))
    cars.s += np.where(v_new > 0.0, 0.5 * (cars.v + v_new) * dt, stop)
    cars.v = v_new

    changing = cars.changing
    cars.lc_clock[changing] += dt
    cars.cooldown[~changing] -= dt
    done = changing & (cars.lc_clock >= drv.lc_time)
    cars.lc_clock[done] = -1.0
    cars.from_lane[done] = cars.lane[done]
    cars.cooldown[done] = np.where(cars.exits[done], EXIT_COOLDOWN_S, COOLDOWN_S)
    # An exiter that can no longer reach the ramp lane before the gore stays on the mainline.
    cars.exits &= ((cars.lane == RAMP)
                   | (cars.s + cars.v * drv.lc_time <= layout.diverge_end + GORE_SLACK_M))
    gone = cars.s > layout.road_end
    return cars.take(~gone) if gone.any() else cars


def _drivers(fleet: Fleet, idx: np.ndarray) -> Fleet:
    """The constants of vehicles ``idx``."""
    return Fleet(*(getattr(fleet, name)[idx] for name in Fleet.__dataclass_fields__))


def _idm(v: np.ndarray, v0: np.ndarray, a: np.ndarray, b: np.ndarray, headway: np.ndarray,
         gap0: np.ndarray, gap: np.ndarray, dv: np.ndarray) -> np.ndarray:
    """IDM acceleration for bumper gap ``gap`` (inf: free road) and approach rate ``dv``."""
    wanted = gap0 + np.maximum(0.0, v * headway + v * dv / (2.0 * np.sqrt(a * b)))
    free = np.maximum(a * (1.0 - (v / v0) ** 4), -b)
    return free - a * (wanted / np.maximum(gap, 0.01)) ** 2


def _bumper_gap(cars: Cars, drv: Fleet, back: np.ndarray, front: np.ndarray) -> np.ndarray:
    """Gap between the rear of ``front`` and the front of ``back`` (inf where either is -1)."""
    both = (back >= 0) & (front >= 0)
    b, f = np.where(both, back, 0), np.where(both, front, 0)
    return np.where(both, cars.s[f] - cars.s[b] - 0.5 * (drv.length[f] + drv.length[b]), np.inf)


def _follow(cars: Cars, drv: Fleet, f: np.ndarray, lead: np.ndarray,
            v0: np.ndarray) -> np.ndarray:
    """IDM acceleration of vehicles ``f`` behind ``lead`` (-1: none)."""
    dv = np.where(lead >= 0, cars.v[f] - cars.v[np.maximum(lead, 0)], 0.0)
    return _idm(cars.v[f], v0, drv.accel[f], drv.decel[f], drv.headway[f], drv.gap0[f],
                _bumper_gap(cars, drv, f, lead), dv)


def _accelerations(cars: Cars, drv: Fleet, index: LaneIndex, v0: np.ndarray,
                   layout: Layout) -> np.ndarray:
    """Every vehicle's acceleration (m/s^2) before lane changes are decided."""
    everyone = np.arange(cars.s.size)
    acc = _follow(cars, drv, everyone, index.ahead(cars.lane, cars.s), v0)
    # Mid-change a vehicle still has to respect its leader in the lane it is leaving.
    moving = np.flatnonzero(cars.changing)
    if moving.size:
        behind_old = _follow(cars, drv, moving, index.ahead(cars.from_lane[moving],
                                                            cars.s[moving]), v0[moving])
        acc[moving] = np.minimum(acc[moving], behind_old)
    if layout.on_ramp:
        acc = np.minimum(acc, _lane_end_braking(cars, drv, v0, layout))
    acc = np.minimum(acc, _gap_seeking(cars, drv, index, v0, layout))
    return np.maximum(acc, -MAX_BRAKE)


def _lane_end_braking(cars: Cars, drv: Fleet, v0: np.ndarray, layout: Layout) -> np.ndarray:
    """Braking of mergers for the end of the acceleration lane (inf for everyone else).

    Kinematic braking once stopping needs more than the comfortable deceleration, and IDM's
    standstill term to hold them at the end.
    """
    merging = (cars.lane == RAMP) & ~cars.exits
    gap = layout.merge_end - cars.s - 0.5 * drv.length
    hold = _idm(cars.v, v0, drv.accel, drv.decel, np.zeros_like(gap), drv.gap0, gap,
                np.zeros_like(gap))
    need = cars.v * cars.v / (2.0 * np.maximum(gap - drv.gap0, 0.1))
    brake = np.minimum(hold, np.where(need > drv.decel, -need, np.inf))
    return np.where(merging, brake, np.inf)


def _gap_seeking(cars: Cars, drv: Fleet, index: LaneIndex, v0: np.ndarray,
                 layout: Layout) -> np.ndarray:
    """Gentle braking that makes room for route lane changes (inf where it does not apply).

    A merger on the acceleration lane falls in behind the lane-2 vehicle ahead of it, braking at
    most comfortably. An exiter within reach of the gore does the same behind the vehicle ahead
    in the lane it needs, unless they already overlap; a courteous lane-2 driver does it behind
    a merger ahead of it where braking at most ``YIELD_BRAKE`` suffices. A vehicle already
    alongside drives on, since stopping there would block the very gap it means to open.
    """
    out = np.full(cars.s.size, np.inf)
    steady = ~cars.changing
    on_merge = steady & (cars.s >= layout.merge_start) & (cars.s <= layout.merge_end)
    merger = on_merge & (cars.lane == RAMP) & ~cars.exits
    exiter = steady & cars.exits & (cars.lane < RAMP) & (_exit_urgency(cars, layout) > 0.0)
    seek = np.flatnonzero(merger | exiter)
    if seek.size:
        need = np.where(merger[seek], RAMP - 1, cars.lane[seek] + 1)
        lead = index.ahead(need, cars.s[seek])
        # An exiter only lines up with vehicles on the deceleration lane, not with mergers.
        lead = np.where((need == RAMP) & (cars.s[np.maximum(lead, 0)] < layout.diverge_start),
                        -1, lead)
        acc = np.maximum(_follow(cars, drv, seek, lead, v0[seek]), -drv.decel[seek])
        behind = _bumper_gap(cars, drv, seek, lead) > 0.0
        out[seek] = np.where(merger[seek] | behind, acc, np.inf)
    y = np.flatnonzero(on_merge & (cars.lane == RAMP - 1) & (drv.polite > YIELD_POLITENESS))
    if y.size:
        lead = index.ahead(np.full(y.size, RAMP), cars.s[y])
        acc = _follow(cars, drv, y, lead, v0[y])
        yields = (lead >= 0) & merger[np.maximum(lead, 0)] & (acc >= -YIELD_BRAKE)
        out[y] = np.where(yields, acc, np.inf)
    return out


def _exit_urgency(cars: Cars, layout: Layout) -> np.ndarray:
    """0 .. 1 as the road left for the lane changes an exiter still needs runs out."""
    changes_left = np.maximum(RAMP - cars.lane, 1)
    return np.clip(1.0 - (layout.diverge_end - cars.s) / (changes_left * EXIT_PLAN_M), 0.0, 1.0)


def _merge_progress(s: np.ndarray, layout: Layout) -> np.ndarray:
    """0 .. 1 along the acceleration lane."""
    length = max(layout.merge_end - layout.merge_start, 1.0)
    return np.clip((s - layout.merge_start) / length, 0.0, 1.0)


def _lane_changes(cars: Cars, drv: Fleet, index: LaneIndex, acc: np.ndarray, v0: np.ndarray,
                  layout: Layout) -> tuple[np.ndarray, np.ndarray]:
    """Vehicles that start a lane change now, and their target lanes (MOBIL)."""
    best = np.full(cars.s.size, -np.inf)
    target = np.zeros(cars.s.size, dtype=np.int64)
    ready = ~cars.changing & (cars.cooldown <= 0.0)
    for side in (-1, 1):
        tgt = cars.lane + side
        cand = np.flatnonzero(ready & _allowed(cars, drv, tgt, side, layout))
        if not cand.size:
            continue
        gain = (_mobil_gain(cars, drv, index, acc, v0, cand, tgt[cand], layout)
                + _route_bias(cars, cand, side, layout) - drv.threshold[cand])
        better = gain > best[cand]
        best[cand[better]] = gain[better]
        target[cand[better]] = tgt[cand[better]]
    chosen = np.flatnonzero(best > 0.0)
    return _without_conflicts(chosen, target[chosen], cars.lane[chosen], cars.s[chosen],
                              best[chosen])


def _allowed(cars: Cars, drv: Fleet, tgt: np.ndarray, side: int, layout: Layout) -> np.ndarray:
    """Lanes that exist and routes that permit the change."""
    ok = (tgt >= 0) & (tgt <= RAMP)
    # Changes to or from lane 3 must end beside the mainline (a little past the gore is fine).
    ends = cars.s + cars.v * drv.lc_time
    ok &= (tgt != RAMP) | (cars.exits & (cars.s >= layout.diverge_start)
                           & (ends <= layout.diverge_end + GORE_SLACK_M))
    ok &= (cars.lane != RAMP) | (~cars.exits & (cars.s >= layout.merge_start)
                                 & (ends <= layout.merge_end))
    if side < 0:
        ok &= ~cars.exits
    return ok


def _mobil_gain(cars: Cars, drv: Fleet, index: LaneIndex, acc: np.ndarray, v0: np.ndarray,
                cand: np.ndarray, tgt: np.ndarray, layout: Layout) -> np.ndarray:
    """MOBIL incentive of moving ``cand`` to ``tgt``; -inf where the change is unsafe."""
    s, lane = cars.s[cand], cars.lane[cand]
    lead, follow = index.ahead(tgt, s, level=True), index.behind(tgt, s)
    acc_self = _follow(cars, drv, cand, lead, v0[cand])
    # The new follower would get the changer as its leader ...
    has_f = follow >= 0
    f = np.where(has_f, follow, cand)
    acc_f = np.where(has_f, _follow(cars, drv, f, cand, v0[f]), 0.0)
    # ... and the old follower the changer's current leader.
    old = index.behind(lane, s)
    has_o = old >= 0
    o = np.where(has_o, old, cand)
    acc_o = np.where(has_o, _follow(cars, drv, o, index.ahead(lane, s), v0[o]), 0.0)

    # A merger or exiter running out of road accepts a harder cut-in.
    urgency = np.where(cars.exits[cand], _exit_urgency(cars, layout)[cand],
                       np.where(lane == RAMP, _merge_progress(s, layout), 0.0))
    limit = SAFE_BRAKE + (URGENT_BRAKE - SAFE_BRAKE) * urgency
    safe = ((_bumper_gap(cars, drv, cand, lead) > MIN_GAP)
            & (_bumper_gap(cars, drv, follow, cand) > MIN_GAP)
            & (acc_self > -limit) & (acc_f > -limit))
    others = (acc_f - np.where(has_f, acc[f], 0.0)) + (acc_o - np.where(has_o, acc[o], 0.0))
    return np.where(safe, acc_self - acc[cand] + drv.polite[cand] * others, -np.inf)


def _route_bias(cars: Cars, cand: np.ndarray, side: int, layout: Layout) -> np.ndarray:
    """Extra incentive (m/s^2) towards the lane a vehicle's route or courtesy asks for."""
    s, lane, exits = cars.s[cand], cars.lane[cand], cars.exits[cand]
    if side > 0:
        # Exiters drive like everybody else until the gore is within reach.
        urgency = _exit_urgency(cars, layout)[cand]
        return np.where(exits & (urgency > 0.0), EXIT_BIAS + URGENCY_BIAS * urgency, KEEP_RIGHT)
    courtesy = (layout.on_ramp & (lane == RAMP - 1)
                & (s >= layout.merge_start - COURTESY_AHEAD_M) & (s <= layout.merge_end))
    return np.where(lane == RAMP, MERGE_BIAS + URGENCY_BIAS * _merge_progress(s, layout),
                    np.where(courtesy, COURTESY_BIAS, 0.0))


def _without_conflicts(veh: np.ndarray, tgt: np.ndarray, lane: np.ndarray, s: np.ndarray,
                       gain: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Keep the strongest of simultaneous changes that involve a common lane nearby.

    The safety check saw the road before this step, so two vehicles must not claim one gap.
    """
    lo, hi = np.minimum(lane, tgt), np.maximum(lane, tgt)
    kept: list[int] = []
    for i in np.argsort(-gain):
        if all(abs(s[i] - s[j]) > CONFLICT_M or max(lo[i], lo[j]) > min(hi[i], hi[j])
               for j in kept):
            kept.append(int(i))
    keep = np.array(kept, dtype=np.int64)
    return veh[keep], tgt[keep]


def _positions(cars: Cars, fleet: Fleet, layout: Layout) -> np.ndarray:
    """Vehicle centres (x, y): lane centrelines blended by a minimum-jerk lateral profile."""
    w = np.where(cars.changing, np.clip(cars.lc_clock / fleet.lc_time[cars.idx], 0.0, 1.0), 1.0)
    blend = (w ** 3 * (10.0 - 15.0 * w + 6.0 * w * w))[:, None]
    start = _lane_xy(cars.from_lane, cars.s, layout)
    return start + blend * (_lane_xy(cars.lane, cars.s, layout) - start)


def _lane_xy(lane: np.ndarray, s: np.ndarray, layout: Layout) -> np.ndarray:
    """Centreline point of ``lane`` at arc length ``s``."""
    x = s.astype(float)
    y = -(lane + 0.5) * LANE_WIDTH
    ramp = lane == RAMP
    # The on-ramp is the off-ramp's arc mirrored in x, ending where the acceleration lane starts.
    on = ramp & (s < layout.merge_start)
    dx, dy = _along_arc(layout.merge_start - s[on])
    x[on], y[on] = layout.merge_start - dx, y[on] + dy
    off = ramp & (s > layout.diverge_end)
    dx, dy = _along_arc(s[off] - layout.diverge_end)
    x[off], y[off] = layout.diverge_end + dx, y[off] + dy
    return np.stack([x, y], axis=1)


def _ramp_arc() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Arc length u and offsets (dx, dy) of the ramp from its nose, on a fine table."""
    u = np.arange(0.0, _ARC_LENGTH + _ARC_STEP, _ARC_STEP)
    r = np.clip(u / TURN_M, 0.0, 1.0)
    heading = TURN_RAD * r * r * (3.0 - 2.0 * r)
    mid = 0.5 * (heading[1:] + heading[:-1])
    dx = np.concatenate([[0.0], np.cumsum(np.cos(mid) * _ARC_STEP)])
    dy = -np.concatenate([[0.0], np.cumsum(np.sin(mid) * _ARC_STEP)])
    return u, dx, dy


_ARC = _ramp_arc()


def _along_arc(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    table_u, dx, dy = _ARC
    return np.interp(u, table_u, dx), np.interp(u, table_u, dy)


def _by_first_appearance(vehicle: np.ndarray) -> np.ndarray:
    """Renumber vehicles 0, 1, ... in the order they first appear in the recording."""
    if not vehicle.size:
        return vehicle
    _, first, inverse = np.unique(vehicle, return_index=True, return_inverse=True)
    rank = np.empty(first.size, dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(first.size)
    return rank[inverse.reshape(-1)]
