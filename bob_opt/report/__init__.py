"""Reports and plots. Plot modules import matplotlib themselves (Agg backend)."""
