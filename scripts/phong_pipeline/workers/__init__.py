"""What the stages call inside the workers: the Blender and POV-Ray runners, the built-in scenes, EXR files."""
