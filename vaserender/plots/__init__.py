"""vaserender.plots."""
