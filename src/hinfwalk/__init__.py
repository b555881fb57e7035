"""hinfwalk: robust orbital stabilization of underactuated walking robots.

The package follows the pipeline of Montano et al. (2016):
``model`` -> ``gait`` -> ``transverse`` -> ``riccati`` -> ``control`` -> ``sim``
-> ``experiments``. Each stage imports only from earlier ones.
"""

__version__ = "0.1.0"
