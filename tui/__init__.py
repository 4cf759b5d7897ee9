"""The terminal faces of hfdlab: the command line and the Textual app."""
