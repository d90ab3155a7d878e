"""chelonia: design, fabricate and teach laminate crawling robots inspired by sea turtles."""

__version__ = "0.1.0"
