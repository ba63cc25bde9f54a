"""Frames a UAV engineer uses, converted on input to the package's own: compass bearings,
the meteorological wind ("from"), and a local east-north frame from a latitude/longitude
origin.

The package's convention, which every result keeps: positions ``x, y`` in metres in a
plane, headings ``phi`` in radians counter-clockwise from ``+x`` (``eqn:model``), and a wind
velocity ``[w_x, w_y]`` that says where the air moves to (:mod:`encircle.model.wind`).
With ``x`` east and ``y`` north (the local ENU frame below):

- a **compass bearing** ``b`` (degrees, clockwise from north) is the heading
  ``phi = pi/2 - radians(b)``: north 0 -> ``pi/2``, east 90 -> 0, south 180 -> ``-pi/2``,
  west 270 -> ``-pi`` (:func:`heading_from_bearing`; back: :func:`bearing_from_heading`);
- a wind of speed ``s`` **from** bearing ``b`` (meteorological: where it comes from) blows
  towards ``b + 180``, so ``[w_x, w_y] = -s [sin b, cos b]`` (:func:`wind_from`; the sine
  and cosine of a multiple of 90 degrees are exact, so a wind from 270 at 5 m/s is
  ``[5.0, 0.0]`` to the bit);
- a point at latitude, longitude (degrees, WGS84) has the local **ENU** coordinates
  (east, north) of the tangent plane at an origin ``lat0, lon0, alt0``, from
  ``pymap3d.geodetic2enu`` (:func:`enu_from_geodetic`), the point taken at the origin's
  altitude and the up component dropped (the model is planar). A local NED pair
  ``(north, east)`` is the same plane with its axes swapped: ``x = east``, ``y = north``.

In a scenario file, the ``[frame]`` table (:func:`read_frame`) holds ``heading`` (``"math"``,
the default, or ``"compass"``: every heading in the file, ``initial``'s ``phi`` and
``target.heading``, is a bearing in degrees) and ``origin`` (``[lat0, lon0]`` or ``[lat0,
lon0, alt0]``, for the ``latlon`` keys of waypoints and recorded tracks);
``[wind]`` takes ``speed`` and ``from`` instead of ``velocity`` (:func:`read_wind_table`).
The keys are documented with the scenario file, :doc:`/formats/scenario`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from encircle.errors import ValidationError, check_array, check_choice, check_real
from encircle.io.checking import Context, check_keys, read_number, read_str, read_vector
from encircle.model.limits import SPEED_MAX

__all__ = ["HEADINGS", "FRAME_KEYS", "WIND_FROM_KEYS", "BEARING_MAX", "Frame",
           "heading_from_bearing", "bearing_from_heading", "wind_from", "enu_from_geodetic",
           "read_frame", "read_wind_table"]

#: the values of ``frame.heading``: mathematical angles (radians, counter-clockwise from +x)
#: or compass bearings (degrees, clockwise from north)
HEADINGS = ("math", "compass")
#: the keys of a ``[frame]`` table
FRAME_KEYS = ("heading", "origin")
#: the keys ``[wind]`` takes instead of ``velocity``
WIND_FROM_KEYS = ("speed", "from")
#: bearings (degrees) are within ``[-BEARING_MAX, BEARING_MAX]``: one turn either way
BEARING_MAX = 360.0


def _check_bearing(field: str, b: ArrayLike) -> np.ndarray:
    try:
        a = None if isinstance(b, (str, bool)) else np.asarray(b, dtype=float)
    except (TypeError, ValueError):  # not numbers
        a = None
    if a is None or not np.all(np.isfinite(a)) or not np.all(np.abs(a) <= BEARING_MAX):
        raise ValidationError(field, b, f"a finite compass bearing in degrees, within "
                                        f"[-{BEARING_MAX:g}, {BEARING_MAX:g}]")
    return a


def heading_from_bearing(bearing: ArrayLike, field: str = "bearing") -> float | np.ndarray:
    """The heading ``phi = pi/2 - radians(bearing)`` (rad, counter-clockwise from ``+x`` =
    east) of a compass bearing (degrees, clockwise from north; finite, within +-360); a
    number for a number, an array for an array. Bad bearings raise a
    :class:`~encircle.errors.ValidationError` naming ``field``."""
    a = _check_bearing(field, bearing)
    phi = math.pi / 2 - np.radians(a)
    return float(phi) if phi.ndim == 0 else phi


def bearing_from_heading(phi: ArrayLike) -> float | np.ndarray:
    """The compass bearing (degrees in ``[0, 360)``) of a heading ``phi`` (rad,
    counter-clockwise from ``+x`` = east): the inverse of :func:`heading_from_bearing`,
    for reading results in compass terms."""
    b = np.mod(90.0 - np.degrees(np.asarray(phi, dtype=float)), 360.0)
    return float(b) if b.ndim == 0 else b


def _sincos_degrees(deg: float) -> tuple[float, float]:
    """``(sin, cos)`` of an angle in degrees, exact at multiples of 90 (the angle reduced to
    ``[-45, 45]`` first, then the quadrant's signs and swap)."""
    q = round(deg / 90.0)
    r = deg - 90.0 * q
    s, c = math.sin(math.radians(r)), math.cos(math.radians(r))
    return [(s, c), (c, -s), (-s, -c), (-c, s)][int(q) % 4]


def wind_from(speed: float, bearing: float, field: str = "wind") -> tuple[float, float]:
    """The wind velocity ``[w_x, w_y]`` (m/s, where the air moves to; ``x`` east, ``y``
    north) of a wind of ``speed`` m/s (``>= 0``) coming **from** compass ``bearing``
    (degrees; meteorological convention): ``-speed [sin b, cos b]``. Errors name
    ``field.speed`` and ``field.from``."""
    s = check_real(f"{field}.speed", speed, ge=0, le=SPEED_MAX)
    b = float(_check_bearing(f"{field}.from", bearing))
    sb, cb = _sincos_degrees(b)
    return (-s * sb + 0.0, -s * cb + 0.0)  # + 0.0: no negative zeros


def _check_origin(field: str, origin: ArrayLike) -> tuple[float, float, float]:
    o = check_array(field, origin, (None,))
    if o.shape[0] not in (2, 3):
        raise ValidationError(field, list(o), "[lat0, lon0] or [lat0, lon0, alt0] (degrees, "
                                             "degrees, m)")
    if not -90.0 <= o[0] <= 90.0:
        raise ValidationError(f"{field}[0]", float(o[0]), "a latitude in [-90, 90] degrees")
    if not -180.0 <= o[1] <= 180.0:
        raise ValidationError(f"{field}[1]", float(o[1]), "a longitude in [-180, 180] degrees")
    return float(o[0]), float(o[1]), float(o[2]) if o.shape[0] == 3 else 0.0


def enu_from_geodetic(latlon: ArrayLike, origin: ArrayLike,
                      field: str = "latlon") -> np.ndarray:
    """Local east, north coordinates ``(K, 2)`` in metres of points ``latlon (K, 2)``
    (latitude, longitude in degrees, WGS84) in the tangent plane at ``origin`` = ``[lat0,
    lon0]`` or ``[lat0, lon0, alt0]`` (degrees, degrees, m; ``alt0`` default 0), by
    ``pymap3d.geodetic2enu``, each point taken at the origin's altitude (the up component,
    the Earth's curvature below the plane, is dropped: the model is planar).

    Latitudes must lie in ``[-90, 90]``, longitudes in ``[-180, 180]``; a bad point raises a
    :class:`~encircle.errors.ValidationError` naming ``field[i]`` (``field`` for its shape),
    a bad origin ``origin``."""
    import pymap3d

    lat0, lon0, alt0 = _check_origin("origin", origin)
    pts = check_array(field, latlon, (None, 2))
    for i, (lat, lon) in enumerate(pts):
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise ValidationError(f"{field}[{i}]", [float(lat), float(lon)],
                                  "[lat, lon] with the latitude in [-90, 90] and the longitude "
                                  "in [-180, 180] degrees")
    e, n, _ = pymap3d.geodetic2enu(pts[:, 0], pts[:, 1], np.full(len(pts), alt0),
                                   lat0, lon0, alt0, deg=True)
    return np.column_stack([np.asarray(e, float), np.asarray(n, float)]).reshape(len(pts), 2)


@dataclass(frozen=True)
class Frame:
    """How a scenario file's headings and geodetic points are given (a ``[frame]`` table).

    Parameters
    ----------
    heading : str
        ``"math"`` (radians, counter-clockwise from ``+x``; the default) or ``"compass"``
        (degrees, clockwise from north, ``x`` east and ``y`` north).
    origin : tuple of float or None
        ``(lat0, lon0, alt0)``: the origin of the local ENU frame of the ``latlon`` keys
        (None: not given; those keys are then refused).
    """

    heading: str = "math"
    origin: tuple | None = None

    def __post_init__(self):
        check_choice("frame.heading", self.heading, HEADINGS)
        if self.origin is not None:
            object.__setattr__(self, "origin", _check_origin("frame.origin", self.origin))

    def heading_of(self, field: str, value: ArrayLike) -> float | np.ndarray:
        """A heading as the file gives it -> radians, counter-clockwise from ``+x``."""
        if self.heading == "math":
            return value
        return heading_from_bearing(value, field)

    def local(self, field: str, latlon: ArrayLike) -> np.ndarray:
        """Points ``[lat, lon]`` (degrees) -> local ENU ``[x, y]`` (m) about :attr:`origin`."""
        if self.origin is None:
            raise ValidationError("frame.origin", None, f"[lat0, lon0] or [lat0, lon0, alt0] "
                                  f"(degrees, degrees, m), the origin of the local frame of "
                                  f"{field}, which is in latitude and longitude")
        return enu_from_geodetic(latlon, self.origin, field)


def read_frame(ctx: Context, d: object) -> Frame:
    """A ``[frame]`` table (``heading``, ``origin``) -> :class:`Frame`."""
    check_keys(ctx, d, FRAME_KEYS, "frame")
    kw: dict = {}
    if "heading" in d:
        kw["heading"] = read_str(ctx, "frame.heading", d["heading"])
    if "origin" in d:
        kw["origin"] = tuple(read_vector(ctx, "frame.origin", d["origin"]))
    try:
        return Frame(**kw)
    except ValidationError as e:
        ctx.from_validation(e)


def read_wind_table(ctx: Context, d: object) -> object:
    """A ``[wind]`` table with ``speed`` and ``from`` (the meteorological convention) ->
    the same table with ``velocity`` instead (:func:`wind_from`); any other table as it is
    (its reader checks it)."""
    if not isinstance(d, dict) or not any(k in d for k in WIND_FROM_KEYS):
        return d
    for k in WIND_FROM_KEYS:
        if k not in d:
            other = WIND_FROM_KEYS[1 - WIND_FROM_KEYS.index(k)]
            ctx.fail(f"wind.{k}", f"wind.{k} is missing: a wind given by wind.{other} needs "
                                  "wind.speed (m/s) and wind.from (compass degrees)")
    if "velocity" in d:
        ctx.range_error("wind.velocity", d["velocity"], "omitted when wind.speed and wind.from "
                                                        "are given")
    speed = read_number(ctx, "wind.speed", d["speed"])
    bearing = read_number(ctx, "wind.from", d["from"])
    try:
        velocity = wind_from(speed, bearing, "wind")
    except ValidationError as e:
        ctx.from_validation(e)
    out = {k: v for k, v in d.items() if k not in WIND_FROM_KEYS}
    out["velocity"] = list(velocity)
    return out
