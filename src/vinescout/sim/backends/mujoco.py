"""MuJoCo backend: a rigid-body Crazyflie 2.1 with a cascaded controller in the true world.

Where the kinematic backend moves a point mass, this one integrates a free rigid body
(RK4, 2 ms) driven by one body-frame thrust and three body moments, the simplified
actuation of MuJoCo Menagerie's ``bitcraze_crazyflie_2``. A controller inside the
backend turns the episode's velocity command into those inputs, as the onboard firmware
would: velocity and altitude errors -> desired acceleration -> desired thrust direction
and magnitude -> attitude PD -> moments. The drone therefore lags, tilts and overshoots
like a real one, and its ToF rays tilt with the body.

The model is written from the ``World`` (rows as boxes, posts and barrels as cylinders,
a ground plane); the ToF frame is cast with ``mj_multiRay`` in the sensor model's zone
directions; contacts come from MuJoCo's own collision detection. A level drone sees what
``ToFSensor`` sees (to about 1e-6 m); from inside an obstacle, i.e. after a collision,
MuJoCo's rays see its far wall where the analytic model reports INVALID.

Moment limit: Menagerie's actuators are normalised to +-1e-5 N m, which against
~2.4e-5 kg m^2 allows 0.42 rad/s^2 of roll: a 1 m/s speed change would take 1.4 s and a
90 deg turn 4.5 s, about a thousandth of what a Crazyflie does. The default here is the
authority its motors have: hovering at 0.265 N of 0.35 N leaves ~0.021 N of thrust per
motor, on a 32.5 mm arm about 2.8e-3 N m of roll or pitch; we use 1e-3 N m on every axis
(~40 rad/s^2), a conservative share of it. The attitude loop still limits the angular
rate it asks for to what the drone can brake before the setpoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from vinescout.errors import VinescoutError
from vinescout.geometry import Pose, wrap_angle
from vinescout.sensing.tof import ToFFrame, ToFSensor, ToFSpec, ZoneStatus
from vinescout.sim.backends.base import register_backend
from vinescout.sim.types import DroneState, EpisodeConfig, VelocityCommand
from vinescout.world.model import World

try:  # optional dependency (the ``sim`` extra): the backend registers either way
    import mujoco
except ModuleNotFoundError:  # pragma: no cover - exercised only without the extra
    mujoco = None

GRAVITY = 9.81
AIR_DENSITY = 1.225
AIR_VISCOSITY = 1.8e-5
MAX_GEOMS = 10_000
"""Most geoms the backend builds. MuJoCo bounds every geom in every physics step and
every ray cast (about 30 ns per geom and step here): near this size an episode runs only
a few times faster than real time (Env 3 with 10 % barrels has about 300 geoms)."""

DRONE_GEOMS = 5  # frame box + four rotors
@dataclass(frozen=True)
class Crazyflie:
    """Mass, inertia and actuation of a Crazyflie 2.1 (Menagerie's simplified model, with
    the moment limit of the real motors: see the module docstring).

    ``arm`` is the motor offset along body x and y (92 mm motor-to-motor diagonal); the
    rotor radius is chosen so the rotors reach the episode's footprint radius along the
    diagonals (13 cm across by default), the disc the kinematic backend collides with.
    """

    mass: float = 0.027
    inertia: tuple[float, float, float] = (2.3951e-5, 2.3951e-5, 3.2347e-5)
    thrust_max: float = 0.35
    moment_max: float = 1e-3
    arm: float = 0.0325
    frame_half: tuple[float, float, float] = (0.02, 0.02, 0.008)
    rotor_half_height: float = 0.003
    rotor_z: float = 0.011

    @property
    def hover_thrust(self) -> float:
        return self.mass * GRAVITY

    @cached_property
    def box(self) -> tuple[float, float, float]:
        """Sides of the box with this mass and inertia: what MuJoCo's fluid model sees."""
        ix, iy, iz = self.inertia
        k = 6.0 / self.mass
        return (math.sqrt(k * (iy + iz - ix)), math.sqrt(k * (ix + iz - iy)), math.sqrt(k * (ix + iy - iz)))

    @cached_property
    def drag_per_mass(self) -> tuple[float, float]:
        """Quadratic drag (1/m) along world x and y of the level body, a = c * v**2, air
        at 1.225 kg/m^3: fed forward so that cruise holds the commanded speed."""
        a, b, c = self.box
        return (0.5 * AIR_DENSITY * b * c / self.mass, 0.5 * AIR_DENSITY * a * c / self.mass)

    def rotor_radius(self, footprint_radius: float) -> float:
        r = footprint_radius - math.sqrt(2.0) * self.arm
        if r <= 0.0:
            raise VinescoutError(f"MuJoCo backend: footprint_radius {footprint_radius} m is inside the motor diagonal "
                             f"({math.sqrt(2.0) * self.arm:.4f} m); the rotors need a positive radius")
        return r


@dataclass(frozen=True)
class Gains:
    """Cascaded controller gains (SI units; rates in 1/s).

    Horizontal: a = kv * (v_cmd - v) + drag - ka * (a_tilt - drag), where a_tilt is the
    acceleration the present tilt gives: the tilt takes about a second to build up and
    unwind, so damping on it keeps a speed step from overshooting. Vertical:
    a = kz * (z_cmd - z) - kvz * vz. Attitude, per axis: a PD,
    M = I * (k_rate * k_angle * e - k_rate * w), written as an angle loop
    (w_ref = k_angle * e) inside a rate loop, with w_ref capped at the rate from which
    ``brake`` times the maximum angular acceleration still stops at the setpoint.
    """

    kv: float = 1.6
    ka: float = 0.3
    kz: float = 9.0
    kvz: float = 6.0
    max_tilt: float = math.radians(20.0)
    k_angle: float = 6.0
    k_rate: float = 50.0
    k_angle_yaw: float = 3.0
    k_rate_yaw: float = 15.0
    brake: float = 0.7


def _box(name: str, pos: tuple[float, float, float], half: tuple[float, float, float], yaw: float,
         rgba: str) -> str:
    return (f'<geom name="{name}" type="box" pos="{pos[0]:.6f} {pos[1]:.6f} {pos[2]:.6f}" '
            f'size="{half[0]:.6f} {half[1]:.6f} {half[2]:.6f}" euler="0 0 {yaw:.9f}" rgba="{rgba}"/>')


def _cylinder(name: str, x: float, y: float, z: float, radius: float, half_h: float, rgba: str) -> str:
    return (f'<geom name="{name}" type="cylinder" pos="{x:.6f} {y:.6f} {z:.6f}" '
            f'size="{radius:.6f} {half_h:.6f}" rgba="{rgba}"/>')


def obstacle_geoms(world: World) -> list[str]:
    """MJCF geoms of the rows (canopy boxes), posts and barrels, named ``row_i``, ...

    Degenerate obstacles (zero length, radius or height) are skipped: MuJoCo refuses
    zero sizes, and a ray model sees nothing there either. Indices keep the world's.
    """
    out: list[str] = []
    for i, r in enumerate(world.rows):
        (x0, y0), (x1, y1) = r.start, r.end
        length = math.hypot(x1 - x0, y1 - y0)
        if length <= 0 or r.canopy_width <= 0 or r.height <= 0:
            continue
        mid = (0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * r.height)
        half = (0.5 * length, 0.5 * r.canopy_width, 0.5 * r.height)
        out.append(_box(f"row_{i}", mid, half, math.atan2(y1 - y0, x1 - x0), "0.2 0.5 0.1 1"))
    for kind, circles, rgba in (("post", world.posts, "0.5 0.4 0.3 1"), ("barrel", world.barrels, "0.1 0.3 0.8 1")):
        for i, c in enumerate(circles):
            if c.radius > 0 and c.height > 0:
                out.append(_cylinder(f"{kind}_{i}", c.x, c.y, 0.5 * c.height, c.radius, 0.5 * c.height, rgba))
    return out


def drone_body(cf: Crazyflie, footprint_radius: float) -> str:
    """The free-flying body: explicit inertia, a frame box and four rotor discs."""
    r = cf.rotor_radius(footprint_radius)
    fx, fy, fz = cf.frame_half
    ix, iy, iz = cf.inertia
    rotors = "".join(
        _cylinder(f"cf_rotor_{k}", sx * cf.arm, sy * cf.arm, cf.rotor_z, r, cf.rotor_half_height, "0.8 0.8 0.9 1")
        for k, (sx, sy) in enumerate(((1, 1), (-1, 1), (-1, -1), (1, -1)))
    )
    return (
        '<body name="cf2" pos="0 0 1">'
        '<freejoint name="cf2_free"/>'
        f'<inertial pos="0 0 0" mass="{cf.mass}" diaginertia="{ix} {iy} {iz}"/>'
        f'<geom name="cf_frame" type="box" size="{fx} {fy} {fz}" rgba="0.1 0.1 0.1 1"/>'
        f'{rotors}'
        '<site name="actuation" pos="0 0 0" size="0.001"/>'
        '</body>'
    )


def world_mjcf(world: World, cf: Crazyflie = Crazyflie(), footprint_radius: float = 0.065,
               timestep: float = 0.002) -> str:
    """The whole MJCF model: options, ground, obstacles, drone and its four actuators."""
    geoms = obstacle_geoms(world)
    n = len(geoms) + 1 + DRONE_GEOMS
    if n > MAX_GEOMS:
        raise VinescoutError(
            f"MuJoCo backend: world {world.name!r} needs {n} geoms ({len(world.rows)} rows, {len(world.posts)} posts, "
            f"{len(world.barrels)} barrels, ground and drone); the limit is MAX_GEOMS = {MAX_GEOMS}, since every "
            f"physics step and ray cast bounds every geom. Use the kinematic backend or a smaller world.")
    u = cf.moment_max
    return (
        '<mujoco model="vinescout_cf2">'
        '<compiler angle="radian" inertiafromgeom="false" autolimits="true"/>'
        f'<option timestep="{timestep}" integrator="RK4" density="{AIR_DENSITY}" viscosity="{AIR_VISCOSITY}"/>'
        '<worldbody>'
        '<geom name="ground" type="plane" size="0 0 0.05" rgba="0.5 0.45 0.35 1"/>'
        + "".join(geoms) + drone_body(cf, footprint_radius) +
        '</worldbody>'
        '<actuator>'
        f'<motor name="thrust" site="actuation" gear="0 0 1 0 0 0" ctrlrange="0 {cf.thrust_max}"/>'
        f'<motor name="moment_x" site="actuation" gear="0 0 0 1 0 0" ctrlrange="{-u} {u}"/>'
        f'<motor name="moment_y" site="actuation" gear="0 0 0 0 1 0" ctrlrange="{-u} {u}"/>'
        f'<motor name="moment_z" site="actuation" gear="0 0 0 0 0 1" ctrlrange="{-u} {u}"/>'
        '</actuator>'
        '</mujoco>'
    )


def _axis_moment(err: float, rate: float, inertia: float, u_max: float, k_angle: float, k_rate: float,
                 brake: float, rate_max: float = math.inf) -> float:
    """Attitude PD on one axis, its rate request capped by the braking distance left."""
    w_ref = k_angle * err
    w_lim = min(math.sqrt(2.0 * brake * (u_max / inertia) * abs(err)), rate_max)
    w_ref = max(-w_lim, min(w_lim, w_ref))
    u = inertia * k_rate * (w_ref - rate)
    return max(-u_max, min(u_max, u))


def cascade(qpos: list[float], qvel: list[float], cmd: VelocityCommand, cf: Crazyflie, g: Gains,
            max_accel: float, max_yaw_rate: float) -> tuple[float, float, float, float]:
    """Velocity command + free-joint state -> (thrust N, body moments N m).

    ``qpos`` = (x, y, z, qw, qx, qy, qz), ``qvel`` = (vx, vy, vz world; wx, wy, wz body).
    """
    _, _, z, qw, qx, qy, qz = qpos
    vx, vy, vz, wx, wy, wz = qvel
    # rotation matrix (body -> world) from the quaternion
    r00 = 1 - 2 * (qy * qy + qz * qz); r01 = 2 * (qx * qy - qw * qz); r02 = 2 * (qx * qz + qw * qy)
    r10 = 2 * (qx * qy + qw * qz); r11 = 1 - 2 * (qx * qx + qz * qz); r12 = 2 * (qy * qz - qw * qx)
    r20 = 2 * (qx * qz - qw * qy); r21 = 2 * (qy * qz + qw * qx); r22 = 1 - 2 * (qx * qx + qy * qy)
    # desired acceleration: horizontal velocity loop (drag fed forward, damped by the
    # acceleration the present tilt already gives), vertical position-velocity loop
    dx, dy = cf.drag_per_mass[0] * abs(vx) * vx, cf.drag_per_mass[1] * abs(vy) * vy
    up = max(r22, 0.2)  # a drone knocked upside down must not divide by zero
    tx, ty = GRAVITY * r02 / up, GRAVITY * r12 / up
    ax = g.kv * (cmd.vx - vx) + dx - g.ka * (tx - dx)
    ay = g.kv * (cmd.vy - vy) + dy - g.ka * (ty - dy)
    a = math.hypot(ax, ay)
    if a > max_accel:
        ax, ay = ax * max_accel / a, ay * max_accel / a
    az = max(-0.5 * GRAVITY, min(cf.thrust_max / cf.mass - GRAVITY, g.kz * (cmd.z - z) - g.kvz * vz))
    # desired specific thrust vector, tilt-limited (altitude first)
    fx, fy, fz = ax, ay, az + GRAVITY
    fh, fh_max = math.hypot(fx, fy), fz * math.tan(g.max_tilt)
    if fh > fh_max:
        fx, fy = fx * fh_max / fh, fy * fh_max / fh
    thrust = max(0.0, min(cf.thrust_max, cf.mass * (fx * r02 + fy * r12 + fz * r22)))
    # desired thrust direction in the body frame -> tilt error about body x and y
    bx = r00 * fx + r10 * fy + r20 * fz
    by = r01 * fx + r11 * fy + r21 * fz
    bz = r02 * fx + r12 * fy + r22 * fz
    bh = math.hypot(bx, by)
    if bh > 1e-12:
        tilt = math.atan2(bh, bz)
        ex, ey = -by / bh * tilt, bx / bh * tilt
    else:
        ex = ey = 0.0
    yaw = math.atan2(r10, r00)
    ez = (cmd.yaw - yaw + math.pi) % (2 * math.pi) - math.pi
    ix, iy, iz = cf.inertia
    u = cf.moment_max
    mx = _axis_moment(ex, wx, ix, u, g.k_angle, g.k_rate, g.brake)
    my = _axis_moment(ey, wy, iy, u, g.k_angle, g.k_rate, g.brake)
    mz = _axis_moment(ez, wz, iz, u, g.k_angle_yaw, g.k_rate_yaw, g.brake, max_yaw_rate)
    return thrust, mx, my, mz


def _yaw(qw: float, qx: float, qy: float, qz: float) -> float:
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def frame_from_ranges(true: np.ndarray, spec: ToFSpec, rng: np.random.Generator | None, pose: Pose) -> ToFFrame:
    """Zone ranges (inf = nothing in range) -> a frame with ``ToFSensor.scan``'s conventions."""
    status = np.full(true.shape, ZoneStatus.VALID, dtype=np.uint8)
    status[~np.isfinite(true)] = ZoneStatus.NO_TARGET
    status[true < spec.min_range] = ZoneStatus.INVALID
    valid = status == ZoneStatus.VALID
    meas = np.where(valid, true, np.nan)
    if rng is not None:
        noise = rng.standard_normal(true.shape) * spec.sigma(np.where(valid, true, 0.0))
        meas = np.where(valid, np.clip(true + noise, spec.min_range, spec.max_range), np.nan)
    return ToFFrame(meas, status, pose)


@register_backend("mujoco")
class MujocoBackend:
    """The ``DroneBackend`` on MuJoCo. ``timestep`` is the physics step; the controller
    runs once per physics step (500 Hz by default), each ``step(dt)`` takes several."""

    name = "mujoco"

    def __init__(self, timestep: float = 0.002, gains: Gains = Gains(), crazyflie: Crazyflie = Crazyflie()) -> None:
        if mujoco is None:
            raise ImportError("the MuJoCo backend needs the 'mujoco' package (pip install 'vinescout[sim]')")
        if not (math.isfinite(timestep) and 0 < timestep <= 0.01):
            raise VinescoutError(f"MuJoCo backend: timestep must be in (0, 0.01] s, got {timestep}")
        self.timestep = timestep
        self.gains = gains
        self.cf = crazyflie
        self._key: tuple | None = None

    # --- model ---------------------------------------------------------------------------
    def _build(self, world: World, footprint_radius: float) -> None:
        """Compile the model once per world (a later reset in the same world reuses it)."""
        key = (world, footprint_radius, self.timestep)
        if self._key is not None and (self._key[0] is world or self._key == key):
            return
        self.model = mujoco.MjModel.from_xml_string(world_mjcf(world, self.cf, footprint_radius, self.timestep))
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.body_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "cf2")
        names = [m.geom(i).name for i in range(m.ngeom)]
        self._labels = [None if m.geom_bodyid[i] == self.body_id else n.replace("_", " ") for i, n in enumerate(names)]
        self._drone_geom = m.geom_bodyid == self.body_id
        self._key = key

    def _setup_tof(self, tof: ToFSpec) -> None:
        """Body-frame unit vectors of every sub-ray, in ``ToFSensor``'s (elevation, azimuth) order."""
        s = ToFSensor(tof, None)
        el, az = np.meshgrid(s._el, s._az, indexing="ij")
        self._dirs = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1).reshape(-1, 3)
        self._mount = np.array([tof.mount_x, 0.0, tof.mount_z])
        n = len(self._dirs)
        self._geomid = np.zeros(n, dtype=np.int32)
        self._dist = np.zeros(n)
        self._rot = np.zeros(9)

    # --- DroneBackend ----------------------------------------------------------------------
    def reset(self, world: World, pose: Pose, config: EpisodeConfig, tof: ToFSpec,
              rng: np.random.Generator) -> DroneState:
        self._build(world, config.footprint_radius)
        self._setup_tof(tof)
        self.config, self.tof = config, tof
        self.rng = rng if config.tof_noise else None
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        yaw = float(wrap_angle(pose.yaw))
        d.qpos[:7] = (pose.x, pose.y, pose.z, math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        d.ctrl[:] = (self.cf.hover_thrust, 0.0, 0.0, 0.0)
        mujoco.mj_forward(m, d)
        self._t = 0.0
        self._hit = None
        self.state = self._read_state()
        return self.state

    def step(self, cmd: VelocityCommand, dt: float) -> DroneState:
        m, d = self.model, self.data
        n = max(1, int(math.ceil(dt / self.timestep - 1e-9)))
        m.opt.timestep = dt / n
        cf, g, c = self.cf, self.gains, self.config
        ctrl = d.ctrl
        self._hit = None
        for _ in range(n):
            ctrl[:] = cascade(d.qpos.tolist(), d.qvel.tolist(), cmd, cf, g, c.max_accel, c.max_yaw_rate)
            mujoco.mj_step(m, d)
            if d.ncon and self._hit is None:
                self._hit = self._contact_label()
        self._t += dt
        self.state = self._read_state()
        return self.state

    def scan(self) -> ToFFrame:
        m, d, spec = self.model, self.data, self.tof
        q = d.qpos
        mujoco.mju_quat2Mat(self._rot, q[3:7])
        rot = self._rot.reshape(3, 3)
        origin = q[:3] + rot @ self._mount
        vec = (self._dirs @ rot.T).reshape(-1)
        mujoco.mj_multiRay(m, d, origin, vec, None, 1, self.body_id, self._geomid, self._dist, None,
                           len(self._dirs), spec.max_range)
        dist = np.where((self._dist >= 0) & (self._dist <= spec.max_range), self._dist, np.inf)
        n, k = spec.n_zones, spec.subrays
        true = dist.reshape(n, k, n, k).min(axis=(1, 3))
        return frame_from_ranges(true, spec, self.rng, self.state.pose)

    def collision(self) -> str | None:
        """The first contact during the last step, else any contact in the current state
        (MuJoCo finds a step's contacts at its start, so the final state is checked too)."""
        if self._hit is not None:
            return self._hit
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)
        return self._contact_label() if self.data.ncon else None

    # --- helpers ---------------------------------------------------------------------------
    def _contact_label(self) -> str | None:
        """Label of the world geom in the first drone-world contact ('row 3', 'ground', ...)."""
        con = self.data.contact
        for g1, g2 in zip(con.geom1.tolist(), con.geom2.tolist()):
            d1, d2 = self._drone_geom[g1], self._drone_geom[g2]
            if d1 != d2:
                return self._labels[g2 if d1 else g1]
        return None

    def _read_state(self) -> DroneState:
        d = self.data
        x, y, z, qw, qx, qy, qz = d.qpos.tolist()
        vx, vy, vz, wx, wy, wz = d.qvel.tolist()
        r20 = 2 * (qx * qz - qw * qy)
        r21 = 2 * (qy * qz + qw * qx)
        r22 = 1 - 2 * (qx * qx + qy * qy)
        return DroneState(self._t, x, y, z, _yaw(qw, qx, qy, qz), vx, vy, vz, r20 * wx + r21 * wy + r22 * wz)
