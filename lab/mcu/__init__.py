"""MCU timing budget: cross-build, emulate, count cycles."""
