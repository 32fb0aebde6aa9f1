"""The command-line tools: argument parsing and error tails; the work is in
the stage packages. ``python -m mine_o3d.<tool>`` runs ``cli/<tool>.py``."""
