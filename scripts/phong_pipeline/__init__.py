"""Phong Approx pipeline: analysis, scenes, export to POV-Ray, renders, comparison, report."""
