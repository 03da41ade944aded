"""Training and evaluation of the hand-gesture classifier (torch); see docs/gesture.md."""
