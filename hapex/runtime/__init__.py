"""asyncio runtime: wires the core to the drivers with one clock object."""
