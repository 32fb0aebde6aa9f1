"""Scene construction: tunnel profile and sweep, rock, equipment assets,
placement rules, clutter, looks and lighting plans, and the walk."""
