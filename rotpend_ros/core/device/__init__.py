"""The device side of the link: the firmware twin (device emulator), its real-time runner on a
transport, and the log of what it received."""
