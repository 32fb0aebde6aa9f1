"""Looking at a dataset: statistics, previews and label fidelity."""
