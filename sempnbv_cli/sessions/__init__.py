"""The NBV loop outside the simulator: a session folder of real captures, fused and planned with the episodes'
own capture, fusion and planner code (`session.py`), and the import of recorded ROS bags (`rosbag.py`)."""
