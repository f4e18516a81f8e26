"""Reliability campaigns over emulated hardware: the fault campaign (:mod:`faults`), the soak
(:mod:`soak`), the stress run (:mod:`stress`) and two hosts over DDS (:mod:`two_hosts`)."""
