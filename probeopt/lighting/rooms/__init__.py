"""probeopt.lighting.rooms: procedural indoor rooms, on top of `probeopt.lighting.outdoor`.

A `Room` is an empty diffuse box [0, W] × [0, D] × [0, H] (ENU, metres) cut into 6 n² patches,
with ceiling panels, spherical lamps and windows that open onto an `OutdoorEnvironment`. Its
radiosity solves B = E + ρ (F B + H^ext) with exact point-to-polygon form factors F
(`form_factor_point_polygon`) and the external irradiance H^ext of lamps, windows and the sun;
`room_radiance` is what a probe inside sees along each direction (W·sr⁻¹·m⁻², linear Rec.709).
`random_room` samples a room from a key, with every shape static so that it vmaps.

It imports `probeopt.lighting.images` and `probeopt.lighting.outdoor`, never the priors.
"""

from ._radiosity import form_factor_point_polygon as form_factor_point_polygon
from ._room import Room as Room
from ._room import box_room as box_room
from ._room import random_room as random_room
from ._room import room_radiance as room_radiance
from ._room import seen_radiance as seen_radiance
from ._room import uniform_albedo as uniform_albedo
