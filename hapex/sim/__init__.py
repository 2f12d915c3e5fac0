"""The simulated rig: contact model of the world boxes feeding the simulated sensor."""
