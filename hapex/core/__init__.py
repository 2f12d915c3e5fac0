"""Pure, synchronous core: no I/O, no clock, no asyncio. Takes states, returns decisions."""
