"""The rig process (process.py): the link and its safety rules outside the ROS interpreter;
its parent's side (client.py): start, watch, stop, and DriverLoop's entry points."""
