"""vaserender.core."""
