"""vaserender.search."""
