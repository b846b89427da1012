"""Input/output: VTU/VTP/PVD writers (vtk.py), checkpoints (checkpoint.py), logging setup
(log.py)."""
