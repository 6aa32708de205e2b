"""probeopt: design, optimize and export 3D-printable shading probes.

The data flow is one way: ``sphere`` → ``partition`` → ``design`` → ``model`` → ``optimize`` →
``fabricate`` / ``prt`` → ``render``. Subpackages are imported lazily by the user
(``import probeopt.partition``); importing ``probeopt`` itself is cheap.
"""

import importlib.metadata

__version__ = importlib.metadata.version("probeopt")
