"""The console scripts that need no ROS, one thin module each (argument parsing, one call).

``predict`` (``railvib_predict``), ``site`` (``railvib_site``), ``campaign``
(``railvib_campaign``), ``score`` (``railvib_score``), ``study`` (``railvib_study``);
``_args``: the shared argument parser (--version, one-line errors, status 2). The ROS tools
(``railvib_launch``, ``railvib_record``, ...) are in :mod:`railvib_ros.nodes`.
"""
