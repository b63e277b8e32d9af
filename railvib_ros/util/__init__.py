"""Small helpers shared by every domain (no physics, no ROS).

``checks`` (range checks whose errors name the parameter, value and range), ``parallel``
(the thread pool and the serial switch of the offline chain), ``signals`` (SIGINT for
programs started with it ignored) and ``notice`` (a progress line for a slow step).
"""
