"""Every knob of the simulator in one typed dataclass, with realistic defaults.

Why one dataclass: a test or ``fdrio demo`` must be able to switch a single
effect off (no Doppler, no ghosts, a perfect IMU) and see what it does, and a
sequence must be reproducible from its configuration and seed alone. The
defaults were tuned by eye and by histogram against real Oxford scans (see
``fdrio compare-scans``); units are in the field comments.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class RouteConfig:
    """The procedural route: straights, turns, roundabouts, stops, speed changes."""

    #: minimum path length of a procedural route, metres
    length_m: float = 2000.0
    #: top speed, m/s
    max_speed: float = 20.0
    #: cruise speeds are drawn from [min_cruise, max_speed], m/s
    min_cruise: float = 6.0
    #: longitudinal acceleration / braking limit, m/s^2
    max_accel: float = 2.0
    #: lateral acceleration limit that sets the speed in curves, m/s^2
    max_lateral_accel: float = 2.5
    #: probability that an element is a roundabout (else a turn or straight)
    p_roundabout: float = 0.12
    #: probability of a full stop after an element (traffic light)
    p_stop: float = 0.2
    #: duration of a stop, seconds
    stop_seconds: float = 6.0
    #: stand still this long at the start (lets the gyro bias be seen), seconds
    initial_rest: float = 3.0
    #: smoothing (time constant) of a real trajectory read from radar_poses.csv, seconds
    trajectory_smoothing: float = 0.5


@dataclass
class WorldConfig:
    """The 2-D world built along the route."""

    #: length of a zone of one character (urban / suburban / open), metres
    zone_length: float = 150.0
    #: probabilities of the zone characters urban, suburban, open
    zone_mix: tuple[float, float, float] = (0.45, 0.35, 0.2)
    #: nothing is placed closer than this to the route (the road), metres
    road_clearance: float = 3.0
    #: facade distance from the route centre line, metres (min, max)
    facade_offset: tuple[float, float] = (6.0, 14.0)
    #: buildings behind the street front (seen through side streets and above
    #: low fences): per 30 m of town on each side, and their distance from the road, metres
    backdrop_per_30m: float = 0.6
    backdrop_offset: tuple[float, float] = (18.0, 70.0)
    #: facade echo at 10 m and normal incidence, dB (sensor output units)
    facade_db: float = 70.0
    #: fraction of power a facade lets through (glass, gaps)
    facade_transmission: float = 0.005
    #: fence echo at 10 m, dB, and the fraction it lets through
    fence_db: float = 68.0
    fence_transmission: float = 0.6
    #: pole / sign echo at 10 m, dB, and spacing along the road, metres
    pole_db: float = 95.0
    pole_spacing: float = 25.0
    #: parked-car echo at 10 m, dB, and the probability per 8 m of kerb
    car_db: float = 92.0
    parked_car_probability: float = 0.25
    #: vegetation blob echo at 10 m, dB, scatterers per blob, blobs per 100 m
    vegetation_db: float = 60.0
    vegetation_points: int = 30
    vegetation_per_100m: float = 6.0
    #: vegetation lets this fraction through
    vegetation_transmission: float = 0.5
    #: ground clutter: scatterers per m^2 within ``clutter_width`` of the road, echo at 10 m
    clutter_density: float = 0.3
    clutter_width: float = 60.0
    clutter_db: float = 40.0
    #: moving vehicles per km of route and their speed range, m/s
    movers_per_km: float = 12.0
    mover_speed: tuple[float, float] = (4.0, 15.0)
    #: scatterer spacing along extended surfaces, metres
    surface_spacing: float = 0.3


@dataclass
class RenderConfig:
    """The radar sensor model (per-azimuth rendering to 8-bit log power)."""

    #: one-way -3 dB beam width, degrees (the two-way pattern is its square)
    beam_width_deg: float = 1.8
    #: side-lobe level relative to the main lobe, dB, and its angular extent, degrees
    side_lobe_db: float = -32.0
    side_lobe_extent_deg: float = 4.0
    #: range spread of one echo (Gaussian sigma), metres
    range_spread_m: float = 0.2
    #: range side lobes of the FFT response: level relative to the peak, dB, and extent, metres
    range_side_lobe_db: float = -48.0
    range_side_lobe_extent_m: float = 3.0
    #: speckle: log-normal spread of an echo's strength from scan to scan, dB
    speckle_db: float = 5.0
    #: receiver gain added to every echo, dB (sets the overall brightness)
    gain_db: float = 11.0
    #: echo loss per decade of range, dB (30: between point target 40 and surface 20)
    range_loss_db: float = 22.0
    #: extra two-way atmospheric / foliage attenuation, dB per metre
    attenuation_db_per_m: float = 0.02
    #: receiver noise amplitude (sensor linear units) far and near the sensor
    noise_far: float = 1.75
    noise_near: float = 2.1
    #: range over which the near-sensor noise decays, metres
    noise_near_range: float = 40.0
    #: facade echo falls as |cos(incidence)| ** this (specular walls are dim at grazing angles)
    incidence_exponent: float = 3.0
    #: receiver saturation: levels above the knee are compressed towards the ceiling, dB (sensor units)
    saturation_knee_db: float = 100.0
    saturation_db: float = 140.0
    #: antenna-feed leakage at the first metres of range, dB, and its extent, metres
    leakage_db: float = 42.0
    leakage_range: float = 1.2
    #: probability that a strong echo also makes a multipath ghost, its loss in dB
    ghost_probability: float = 0.01
    ghost_loss_db: float = 14.0
    #: echoes stronger than this (dB) can make ghosts
    ghost_min_db: float = 60.0
    #: Doppler range shift: measured range = range - beta * closing speed (s; 0 = off)
    doppler_beta: float = 0.049
    #: render every azimuth from the pose at its own time (False: the scan-middle pose)
    motion_distortion: bool = True
    #: rays per azimuth of the occlusion buffer
    occlusion_rays: int = 4


@dataclass
class ImuConfig:
    """The IMU error model (body frame): per-sample white noise, constant biases, a bias random walk."""

    #: gyro white noise standard deviation per sample, rad/s
    gyro_noise: float = 0.002
    #: constant gyro bias, rad/s
    gyro_bias: float = 0.004
    #: gyro bias random walk, rad/s per sqrt(s)
    gyro_bias_walk: float = 2e-5
    #: accelerometer white noise standard deviation per sample, m/s^2
    accel_noise: float = 0.05
    #: constant accelerometer biases (forward, left), m/s^2
    accel_bias: tuple[float, float] = (0.03, -0.02)


@dataclass
class SimConfig:
    """A whole simulated sequence."""

    #: seed of every random draw (world, noise, IMU): same seed, same bytes
    seed: int = 0
    #: "procedural" or the path of a real radar_poses.csv
    route: str = "procedural"
    #: simulate only the first N seconds of the route (None: all of it)
    seconds: float | None = None
    #: start time of a procedural route, UNIX seconds (2021-08-05 13:34 UTC: old Boreas firmware)
    start_time: float = 1628170440.0
    #: parallel rendering processes (0 = one per CPU)
    workers: int = 0
    route_config: RouteConfig = field(default_factory=RouteConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
