"""The designer's panels, one module per folder."""
