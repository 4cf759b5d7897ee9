"""The screens: the lab, training, replay, and the help, list and dialog screens."""
