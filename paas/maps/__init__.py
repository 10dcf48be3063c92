"""Pure-Python OpenDRIVE (.xodr) map library shared by every PaaS service.

Parses ASAM OpenDRIVE 1.4-1.6 road networks (CARLA towns included), samples
lane centrelines and borders with numpy, builds a directed lane graph
(networkx) and plans lane-level routes on it.  No middleware imports: any
service, test or tool can use it.

Modules, one concern each:

* :mod:`~paas.maps.xmltree`  - line-numbered XML tree (pyexpat)
* :mod:`~paas.maps.parser`   - XML to the frozen records of :mod:`~paas.maps.model`
* :mod:`~paas.maps.geometry` - planView primitives, vectorised reference line
* :mod:`~paas.maps.lanes`    - lane offsets/widths, dense lane sampling
* :mod:`~paas.maps.graph`    - lane graph in the driving direction
* :mod:`~paas.maps.signals`  - traffic lights, signs and crosswalks in the map frame
* :mod:`~paas.maps.roadmap`  - :class:`RoadMap`: everything loaded, nearest-lane queries
* :mod:`~paas.maps.routing`  - :func:`plan_route`: global plan as a dense polyline
* :mod:`~paas.maps.cli`      - ``paas map stats FILE.xodr``

Quick use::

    from paas.maps import load_map, plan_route
    town = load_map("Town01.xodr")            # ~0.1 s
    route = plan_route(town, (x, y, yaw), (gx, gy))
    route.x, route.y, route.heading, route.speed_limit

Frames
------
**Map frame** (everything in this package): the OpenDRIVE inertial frame,
right-handed, x east, y north, z up, metres; yaw measured from +x towards +y
(counter-clockwise), radians in (-pi, pi].  Road coordinates (s, t): s along
the road reference line, t to its left; lanes with negative ids lie at
negative t (right of the reference line).

**CARLA world frame** (UE4): left-handed, x forward/east, y flipped, z up;
CARLA yaw is in degrees and clockwise seen from above.  Converting a map-frame
pose to CARLA::

    x_carla = x
    y_carla = -y
    yaw_carla = -yaw            (radians; CARLA's Transform wants degrees(-yaw))

and back with the same formulas (the flip is its own inverse).  CARLA's
``Map.get_waypoint`` / ``Location`` values are in the CARLA frame; the
``.xodr`` files and this library are in the map frame.

**Geo reference**: ``RoadMap.header.geo_reference`` keeps the header's PROJ
string; ``lat_0``/``lon_0`` (0, 0 for every CARLA town) anchor the map frame's
origin for GNSS conversion (transverse Mercator, ``+k=1``).
"""

from paas.maps.errors import MapError, RoutingError
from paas.maps.lanes import MapLane
from paas.maps.model import DRIVABLE_LANE_TYPES, LaneKey, OpenDrive
from paas.maps.parser import parse_xodr
from paas.maps.roadmap import LaneMatch, RoadMap, load_map
from paas.maps.routing import LaneChange, Route, plan_route
from paas.maps.signals import Crosswalk, MapSignal

__all__ = [
    "DRIVABLE_LANE_TYPES",
    "Crosswalk",
    "LaneChange",
    "LaneKey",
    "LaneMatch",
    "MapError",
    "MapLane",
    "MapSignal",
    "OpenDrive",
    "RoadMap",
    "Route",
    "RoutingError",
    "load_map",
    "parse_xodr",
    "plan_route",
]
