"""Animation: posing a trained avatar with new motions."""
