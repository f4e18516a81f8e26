"""The device side of the link: the firmware twin (device emulator)."""
