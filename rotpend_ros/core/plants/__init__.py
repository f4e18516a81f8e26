"""Plant models: each rig is a :class:`~rotpend_ros.core.plants.base.Plant`."""
