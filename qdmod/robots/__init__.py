"""The modular-robot benchmark: morphology trees, wave controllers, PyBullet simulation."""
