"""Colours of the participant's display (RGB), shared by the PFD and its replay. No pygame here."""

BLACK = (0, 0, 0)
WHITE = (255, 255, 255)
GREY = (150, 150, 150)
GREEN = (0, 255, 0)
YELLOW = (255, 220, 0)
