"""Evaluation of bundle results: curvature, mapping to meshes, contacts, separation."""
