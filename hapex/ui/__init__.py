"""Terminal views (rich), with plain-line fallbacks when not on a terminal."""
