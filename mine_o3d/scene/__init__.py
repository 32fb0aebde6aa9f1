"""Scene construction: tunnel profile and sweep, equipment assets, placement rules."""
