"""The ground: a layered viscoelastic half-space in the frequency-wavenumber domain.

``layered``: the layers (``Layer``), the surface response to a disc load by the direct
stiffness method (``LayeredGround``, Kausel & Roësset 1981; private kernels in
``_kernels``) and the track's equivalent support; ``table``: the table of mobilities over
frequency and distance, interpolated (``MobilityTable.build``); ``rayleigh``: the
Rayleigh-wave speed of a half-space.
"""

from railvib_ros.util.lazy import exports

__all__, __getattr__, __dir__ = exports(__name__, {
    "ALGORITHM_VERSION": "layered",
    "Layer": "layered",
    "Quadrature": "layered",
    "COMPONENTS": "layered",
    "LayeredGround": "layered",
    "MobilityTable": "table",
    "TABLE": "table",
    "SUPPORT": "layered",
    "equivalent_support": "layered",
    "cached_equivalent_support": "layered",
    "rayleigh_speed": "rayleigh",
})
