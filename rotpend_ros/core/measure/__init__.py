"""What a rig measures: the encoder count model, velocity estimation, joint_states."""
