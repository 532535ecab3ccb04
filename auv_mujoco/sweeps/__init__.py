"""Monte Carlo sweeps: campaign files, local or Ray workers, results tables and summaries."""
