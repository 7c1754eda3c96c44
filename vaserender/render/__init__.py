"""vaserender.render."""
