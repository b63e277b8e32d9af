"""railvib_ros: a virtual trackside vibration-monitoring installation.

The numerical core (ground, track, unevenness, coupling, octave, hybrid) is plain
numpy/scipy and imports without ROS; ``railvib_ros.nodes`` holds the rclpy adapters.
Time convention e^{+iωt}; SI units; velocity levels re 1e-9 m/s.
"""

__version__ = "0.1.0"
