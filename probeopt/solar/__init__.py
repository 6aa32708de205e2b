"""probeopt.solar: the NREL Solar Position Algorithm in JAX float64, sun paths and
sunrise/transit/sunset.

``sun_position`` is the entry point (a ``SolarPosition`` pytree, jit/vmap/grad compatible);
``sun_path*`` sample the sun over a day, a window, a date range or a year with daylight time
weights (the input of a sun-path lighting prior); ``sun_times`` gives sunrise, transit and
sunset by SPA Appendix A.2. Importing this subpackage imports jax; it refuses to compute
without ``jax_enable_x64``.
"""

from ._angles import angdiff as angdiff
from ._angles import angnormalize as angnormalize
from ._angles import sincosd as sincosd
from ._deltat import decimal_year as decimal_year
from ._deltat import delta_t_espenak_meeus as delta_t_espenak_meeus
from ._position import SolarPosition as SolarPosition
from ._position import sun_position as sun_position
from ._sunpath import SunPath as SunPath
from ._sunpath import sun_path as sun_path
from ._sunpath import sun_path_dates as sun_path_dates
from ._sunpath import sun_path_day as sun_path_day
from ._sunpath import sun_path_window as sun_path_window
from ._sunpath import sun_path_windows as sun_path_windows
from ._sunpath import sun_path_year as sun_path_year
from ._suntimes import SunTimes as SunTimes
from ._suntimes import sun_times as sun_times
from ._time import JulianDay as JulianDay
from ._time import day_times as day_times
from ._time import julian_day_from_datetime64 as julian_day_from_datetime64
from ._time import julian_day_from_jd as julian_day_from_jd
from ._time import julian_day_from_unix as julian_day_from_unix
from ._time import parse_time as parse_time
from ._time import to_julian_day as to_julian_day
from ._window import local_sun_path as local_sun_path
from ._window import local_window as local_window
from ._window import parse_hours as parse_hours
