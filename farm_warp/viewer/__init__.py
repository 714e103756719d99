"""The browser viewer (``python -m farm_warp.view``): a clip played by one or two checkpoints
beside its reference, its error over time and FARM's routes, on viser."""
