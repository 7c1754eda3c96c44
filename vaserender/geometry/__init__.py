"""vaserender.geometry."""
