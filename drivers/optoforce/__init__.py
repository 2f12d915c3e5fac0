"""OptoForce 3-axis sensor: the :class:`ForceSensor` interface, DAQ protocol, transports, mocks."""

from drivers.optoforce.sensor import ForceSample, ForceSensor

__all__ = ["ForceSample", "ForceSensor"]
