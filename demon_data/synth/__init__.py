"""Procedural pairs without Blender: textured boxes and spheres on a ground plane, ray-cast
exactly in torch. Fixture source for tests, demo data, and a cross-check for the renderers."""
