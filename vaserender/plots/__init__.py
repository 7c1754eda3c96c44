"""Figures: dataset histograms and contact sheets (``dataset``), archive heatmaps
and sheets (``archive``), survey figures (``survey``)."""
