"""ROS 1 shells of segue: the only part of the Python package that imports rospy.

* :mod:`segue.ros.params`: one rosparam loader filling the package's Config dataclasses.
* :mod:`segue.ros.conversions`: messages <-> the package's numpy types (round-trip tested).
* :mod:`segue.ros.navigation`: ``NavigationClient`` over the ``move_base`` action (actionlib).
* :mod:`segue.ros.move_base_server`: a move_base-compatible action server over the simulator's
  in-process :class:`segue.sim.navigation_server.NavigationServer`.
* node classes (``sim_node``, ``semantic_mapper_node``, ``explorer_node``); ``scripts/`` holds
  their few-line entry points.

Nothing outside this package imports it; the core modules never know which wiring they run in.
"""
