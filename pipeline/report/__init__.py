"""Figures, tables and HTML pages: consume stage outputs, compute nothing new."""
