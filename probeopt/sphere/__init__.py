"""Directions on the unit sphere: the ENU frame, azimuth/elevation, equirect images,
quadrature grids and real spherical harmonics (conventions in docs/conventions.md), and the
vector primitives that the higher packages share: `dot`, `safe_norm`, `safe_normalize` and
`angle_between` (NaN-safe gradients at zero and parallel vectors), `check_directions` and
`wider_float` (explicit float promotion)."""

from ._angles import azel_to_direction as azel_to_direction
from ._angles import direction_to_azel as direction_to_azel
from ._checks import check_directions as check_directions
from ._checks import check_lmax as check_lmax
from ._dtypes import wider_float as wider_float
from ._equirect import direction_to_equirect as direction_to_equirect
from ._equirect import equirect_directions as equirect_directions
from ._equirect import equirect_grid as equirect_grid
from ._equirect import equirect_lookup as equirect_lookup
from ._equirect import equirect_solid_angles as equirect_solid_angles
from ._equirect import equirect_to_direction as equirect_to_direction
from ._grid import SphereGrid as SphereGrid
from ._grid import fibonacci_grid as fibonacci_grid
from ._grid import gauss_legendre_grid as gauss_legendre_grid
from ._sampling import cosine_fibonacci as cosine_fibonacci
from ._sampling import fibonacci_lattice as fibonacci_lattice
from ._sampling import spherical_triangle_points as spherical_triangle_points
from ._sampling import tangent_frames as tangent_frames
from ._sampling import triangle_constants as triangle_constants
from ._sh import sh_basis as sh_basis
from ._sh import sh_count as sh_count
from ._sh import sh_evaluate as sh_evaluate
from ._sh import sh_index as sh_index
from ._sh import sh_project as sh_project
from ._vectors import angle_between as angle_between
from ._vectors import dot as dot
from ._vectors import safe_norm as safe_norm
from ._vectors import safe_normalize as safe_normalize
