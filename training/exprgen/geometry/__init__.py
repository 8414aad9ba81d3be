"""Geometric features: one definition of a face's shape for humans (468 face-mesh landmarks) and characters
(their landmark vertices seen through the viewer's camera)."""
