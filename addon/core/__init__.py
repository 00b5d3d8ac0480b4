"""bpy-free core of Phong Approx: the models (one definition each), shared by the add-on and the pipeline."""
