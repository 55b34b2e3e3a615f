"""Stage 8, studies over time and space: one-day studies on Dask, seasons (Figs. 6-7), maps."""
