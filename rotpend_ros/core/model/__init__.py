"""The rig model beside the plants: actuators, rig (plant + actuator), integrator."""
