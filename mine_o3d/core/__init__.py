"""The stage that needs nothing else: value types, geometry, the class
registry, errors, random streams and the one boundary to Open3D's types."""
