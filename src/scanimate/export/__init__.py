"""Export of meshes, mesh sequences and skinned avatars (GLB for Blender and web viewers)."""
