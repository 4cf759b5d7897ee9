"""The widgets the screens are built from: map, panels, legend, results, policy."""
