"""What binds the package to ROS 2: the topic contract's names and QoS, parameters from the
core schema, diagnostics, logging gates, the DDS set-up and the nodes' main().

Nodes, tools, the environments and the test harness import this; nothing here imports
rotpend_ros.nodes (nodes are the thin top layer).
"""
