"""probeopt.lighting.outdoor: the physics of daylight, on top of `probeopt.lighting.images`.

An `OutdoorEnvironment` is L(ω) = (1 − c(ω)) L_Preetham(ω) + c(ω) L_overcast(ω) above the
horizon (the Preetham–Shirley–Smits clear sky blended with a procedural cloud layer of density
c) and a Lambertian ground L = a E_h / π below it, lit consistently by the sky and the sun. The
sun is kept analytic (`AnalyticSun`: a direction and a normal irradiance per channel, ESRA beam
with the Kasten–Young air mass), because a 0.53° disk aliases on any practical grid;
`sun_disk_radiance` paints it only for images. `sky_environment` / `sky_envmap` place the sun
at a site and UTC instant with `probeopt.solar`. Radiance is in W·sr⁻¹·m⁻² per linear Rec.709
channel, directions are unit vectors in the ENU frame.

It imports `probeopt.lighting.images` (for `to_envmap`) and no higher lighting layer.
"""

from ._clouds import CloudLayer as CloudLayer
from ._clouds import overcast_radiance as overcast_radiance
from ._clouds import random_clouds as random_clouds
from ._ground import ground_radiance as ground_radiance
from ._ground import horizontal_irradiance as horizontal_irradiance
from ._ground import upper_hemisphere_grid as upper_hemisphere_grid
from ._outdoor import OutdoorEnvironment as OutdoorEnvironment
from ._outdoor import outdoor_environment as outdoor_environment
from ._outdoor import random_outdoor_environment as random_outdoor_environment
from ._outdoor import rasterise_environment as rasterise_environment
from ._site import sky_environment as sky_environment
from ._site import sky_envmap as sky_envmap
from ._sky import SKY_LUMINOUS_EFFICACY as SKY_LUMINOUS_EFFICACY
from ._sky import TURBIDITY_RANGE as TURBIDITY_RANGE
from ._sky import preetham_sky as preetham_sky
from ._sun import AnalyticSun as AnalyticSun
from ._sun import analytic_sun as analytic_sun
from ._sun import beam_normal_irradiance as beam_normal_irradiance
from ._sun import kasten_young_air_mass as kasten_young_air_mass
from ._sun import sun_disk_radiance as sun_disk_radiance
from ._sun import sun_spectral_tint as sun_spectral_tint
