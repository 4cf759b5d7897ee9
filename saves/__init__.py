"""Sessions as files: writing, reading, checking and replaying them."""
