"""Frame conventions of the contract (docs/ICD.md, "Frames and units"), in one place: directions,
and georeferenced positions by a flat-earth approximation. Standard library only, so that the pure
cores (planner, controller, estimator, the simulator's physics) can use them.

Latitude/longitude [deg] near a reference point (the vehicle's EKF origin, message ``Origin``) map to
local NED metres by ArduPilot's own flat-earth model (``Location::get_distance_NED`` and
``Location::offset`` in libraries/AP_Common/Location.cpp; ``RADIUS_OF_EARTH`` and ``LATLON_TO_M`` in
libraries/AP_Math/definitions.h), so that a position means the same metres here as on the vehicle::

    north = R * radians(lat - lat0)                               R = RADIUS_OF_EARTH = 6 378 100 m
    east  = R * radians(lon - lon0) * cos(radians((lat + lat0) / 2))   (lon - lon0 wrapped to [-180, 180))
    down  = alt0 - alt

Its error grows with the square of the distance from the reference (below 1 m within about 10 km at
mid latitudes), which is far more than a UUV's mission area needs.
"""

from __future__ import annotations

import math


def direction_vector(ndim: int, direction_deg: float, elevation_deg: float = 0.0) -> tuple[float, ...]:
    """Unit vector of a direction: ``direction_deg`` from +x (north) towards +y (east); in 3D,
    ``elevation_deg`` positive towards +z (down)."""
    a, e = math.radians(direction_deg), math.radians(elevation_deg)
    if ndim == 2:
        return (math.cos(a), math.sin(a))
    return (math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e))

#: [m] ArduPilot's Earth radius (AP_Math/definitions.h ``RADIUS_OF_EARTH``; not WGS-84's 6 378 137 m)
RADIUS_OF_EARTH = 6378100.0
#: [m] per 1e-7 deg of latitude: ArduPilot's ``LOCATION_SCALING_FACTOR`` (``LATLON_TO_M``),
#: 1e-7 * radians(1) * RADIUS_OF_EARTH
LOCATION_SCALING_FACTOR = 0.011131884502145034
M_PER_DEG = LOCATION_SCALING_FACTOR * 1e7  # [m] per degree of latitude, 111 318.845 m
MAX_LATITUDE = 89.0  # [deg] cos(lat0) must not vanish


def _wrap(dlon: float) -> float:
    return (dlon + 180.0) % 360.0 - 180.0


def _check_reference(lat0: float) -> None:
    if not (math.isfinite(lat0) and abs(lat0) <= MAX_LATITUDE):
        raise ValueError(f"reference latitude {lat0!r} must be finite and within +-{MAX_LATITUDE:g} deg")


def geodetic_to_ned(lat: float, lon: float, alt: float, lat0: float, lon0: float, alt0: float = 0.0
                    ) -> tuple[float, float, float]:
    """Local (north, east, down) [m] of (lat, lon [deg], alt [m, up]) relative to (lat0, lon0, alt0),
    as ArduPilot's ``Location::get_distance_NED`` (the longitude scaled at the mean latitude)."""
    _check_reference(lat0)
    north = (lat - lat0) * M_PER_DEG
    east = _wrap(lon - lon0) * M_PER_DEG * math.cos(math.radians((lat + lat0) * 0.5))
    return north, east, alt0 - alt


def ned_to_geodetic(north: float, east: float, down: float, lat0: float, lon0: float, alt0: float = 0.0
                    ) -> tuple[float, float, float]:
    """The inverse of :func:`geodetic_to_ned`: (lat, lon [deg], alt [m, up]), as ArduPilot's
    ``Location::offset``."""
    _check_reference(lat0)
    lat = lat0 + north / M_PER_DEG
    lon = _wrap(lon0 + east / (M_PER_DEG * math.cos(math.radians((lat + lat0) * 0.5))))
    return lat, lon, alt0 - down


def location_to_ned(lat_e7: int, lon_e7: int, alt: float, ref: tuple[int, int, float]
                    ) -> tuple[float, float, float]:
    """North, east, down [m] of a MAVLink position (lat, lon [1e-7 deg] integers, alt [m, up]) from
    ``ref`` (the same units), computed as ArduPilot's ``Location::get_distance_NED`` does it (the
    longitude difference wrapped in 1e-7 deg, scaled at the mean latitude)."""
    lat0, lon0, alt0 = ref
    scale = math.cos(math.radians((lat_e7 + lat0) * 0.5e-7))
    dlon = lon_e7 - lon0
    if dlon > 1_800_000_000:
        dlon -= 3_600_000_000
    elif dlon < -1_800_000_000:
        dlon += 3_600_000_000
    return ((lat_e7 - lat0) * LOCATION_SCALING_FACTOR, dlon * LOCATION_SCALING_FACTOR * scale,
            -(alt - alt0))


def map_origin_local(origin_geo: tuple[float, ...], ndim: int, lat0: float, lon0: float,
                     alt0: float = 0.0) -> tuple[float, ...]:
    """Local NED position [m] of a georeferenced map's cell (0, 0(, 0)).

    ``origin_geo`` is ``(lat, lon)`` or ``(lat, lon, depth)`` (depth [m] below mean sea level, positive
    down, 0 when absent); (lat0, lon0, alt0 [m above mean sea level]) is the vehicle's EKF origin.  Returns
    ``ndim`` coordinates: (north, east) or (north, east, down) with down = depth + alt0.
    """
    depth = origin_geo[2] if len(origin_geo) > 2 else 0.0
    n, e, d = geodetic_to_ned(origin_geo[0], origin_geo[1], -depth, lat0, lon0, alt0)
    return (n, e) if ndim == 2 else (n, e, d)



def body_to_ned(v_body: tuple[float, ...] | list[float], roll: float, pitch: float,
                yaw: float) -> tuple[float, float, float]:
    """A body-frame vector (x forward, y right, z down) in local NED, for the vehicle's attitude
    (MAVLink ATTITUDE: roll, pitch, yaw [rad], the aerospace Z-Y-X sequence):
    ``v_ned = Rz(yaw) Ry(pitch) Rx(roll) v_body``. Raises ValueError for anything but three finite
    components and finite angles."""
    if len(v_body) != 3:
        raise ValueError(f"v_body must have 3 components (x forward, y right, z down), got {len(v_body)}")
    x, y, z = (float(c) for c in v_body)
    if not all(math.isfinite(c) for c in (x, y, z, roll, pitch, yaw)):
        raise ValueError(f"body_to_ned needs finite numbers, got v_body={v_body!r}, "
                         f"attitude=({roll!r}, {pitch!r}, {yaw!r})")
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    n = cy * cp * x + (cy * sp * sr - sy * cr) * y + (cy * sp * cr + sy * sr) * z
    e = sy * cp * x + (sy * sp * sr + cy * cr) * y + (sy * sp * cr - cy * sr) * z
    d = -sp * x + cp * sr * y + cp * cr * z
    return (n, e, d)


def ned_to_heading_frame(v_ned: tuple[float, ...] | list[float], yaw: float) -> tuple[float, float, float]:
    """A local NED vector in the frame ArduSub reads MAV_FRAME_BODY_FRD (and BODY_NED) velocity
    targets in: x forward and y right along the vehicle's heading ``yaw`` [rad], z down (ArduSub
    rotates x/y by the heading alone, ``rotate_body_frame_to_NE``). Inverse of that rotation:
    ``x = n cos(yaw) + e sin(yaw)``, ``y = -n sin(yaw) + e cos(yaw)``."""
    if len(v_ned) != 3:
        raise ValueError(f"v_ned must have 3 components (north, east, down), got {len(v_ned)}")
    n, e, d = (float(c) for c in v_ned)
    if not all(math.isfinite(c) for c in (n, e, d, yaw)):
        raise ValueError(f"ned_to_heading_frame needs finite numbers, got v_ned={v_ned!r}, yaw={yaw!r}")
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (cy * n + sy * e, -sy * n + cy * e, d)
