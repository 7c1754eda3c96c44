"""vaserender.bench."""
