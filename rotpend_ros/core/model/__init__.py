"""The rig model beside the plants: actuators, rig (plant + actuator), integrator, and the
robot description (URDF) generated from it."""
