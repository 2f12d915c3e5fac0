"""hapex: feel a grid of cubes with a stick held by a Kinova JACO2 arm.

Layers (dependencies point down only): ``hapex.cli`` -> ``hapex.runtime`` -> ``hapex.core``;
``drivers`` is a standalone package that never imports hapex.
"""

__version__ = "0.1.0"
