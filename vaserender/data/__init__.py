"""vaserender.data."""
