"""The world: geometry of walls, the Social Force Model's forces, navigation toward goals, and the
scenes. Pure functions in SI units; imports nothing of sfmnn but errors."""
